"""PSS/E files: the RAW power-flow reader and the DYR dynamic-data reader.

:func:`read_raw` (:mod:`cases.psse.raw`) and :func:`read_dyr` (:mod:`cases.psse.dyr`)
parse the files into record tables; :func:`attachments` checks which machine, exciter,
governor and stabilizer models a DYR file attaches to the generators of a RAW file.
:func:`from_psse` (:mod:`cases.psse.convert`) converts them into a :class:`cases.model.Case`
(DYR parameter names mapped to model columns through ``dyr_targets.json``, written by
``python -m modelgen.devices``); :mod:`cases.psse.overlay` adds what PSS/E files lack (SVCs, a
PMU placement, a sweep) and writes the case folder of ``python -m cases.convert --raw``.
"""
from cases.psse.convert import convert_psse, from_psse
from cases.psse.dyr import MODELS, DyrData, attachments, read_dyr
from cases.psse.raw import RawData, read_raw

__all__ = ["read_raw", "RawData", "read_dyr", "DyrData", "attachments", "MODELS", "from_psse", "convert_psse"]
