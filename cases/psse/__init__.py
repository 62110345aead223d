"""PSS/E files: the RAW power-flow reader and the DYR dynamic-data reader.

:func:`read_raw` (:mod:`cases.psse.raw`) and :func:`read_dyr` (:mod:`cases.psse.dyr`)
parse the files into record tables; :func:`attachments` checks which machine, exciter,
governor and stabilizer models a DYR file attaches to the generators of a RAW file.
Converting the tables into a :class:`cases.model.Case` is a later step.
"""
from cases.psse.dyr import MODELS, DyrData, attachments, read_dyr
from cases.psse.raw import RawData, read_raw

__all__ = ["read_raw", "RawData", "read_dyr", "DyrData", "attachments", "MODELS"]
