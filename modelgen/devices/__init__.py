"""The device models of factsdse: importing this package registers each of them.

One line per model (its file registers the class with :func:`modelgen.registry.register`).
Modules are imported in alphabetical order (isort), and that registration order is the
order of the device groups within a case table in every system.
"""
from modelgen.devices import (
    ac4a,  # noqa: F401  exciter "ac4a"
    classical,  # noqa: F401  machine "classical"
    constant_impedance_load,  # noqa: F401  load "zload"
    esac1a,  # noqa: F401  exciter "esac1a"
    esac6a,  # noqa: F401  exciter "esac6a"
    esdc1a,  # noqa: F401  exciter "esdc1a"
    esdc2a,  # noqa: F401  exciter "esdc2a"
    esst1a,  # noqa: F401  exciter "esst1a"
    esst3a,  # noqa: F401  exciter "esst3a"
    esst4b,  # noqa: F401  exciter "esst4b"
    exac1,  # noqa: F401  exciter "exac1"
    exac2,  # noqa: F401  exciter "exac2"
    exdc2,  # noqa: F401  exciter "exdc2"
    expic1,  # noqa: F401  exciter "expic1"
    exst1,  # noqa: F401  exciter "exst1"
    gencls,  # noqa: F401  machine "gencls"
    genrou,  # noqa: F401  machine "genrou"
    gensal,  # noqa: F401  machine "gensal"
    ggov1,  # noqa: F401  governor "ggov1"
    hygov,  # noqa: F401  governor "hygov"
    ieeeg1,  # noqa: F401  governor "ieeeg1"
    ieeest,  # noqa: F401  stabilizer "ieeest"
    ieeet1,  # noqa: F401  exciter "ieeet1"
    ieeex1,  # noqa: F401  exciter "ieeex1"
    infinite_bus,  # noqa: F401  source "infinite_bus"
    pss1a,  # noqa: F401  stabilizer "pss1a"
    pss2a,  # noqa: F401  stabilizer "pss2a"
    scrx,  # noqa: F401  exciter "scrx"
    sexs,  # noqa: F401  exciter "sexs"
    st2cut,  # noqa: F401  stabilizer "st2cut"
    svc_type1,  # noqa: F401  facts "svc_type1"
    tgov1,  # noqa: F401  governor "tgov1"
    two_axis,  # noqa: F401  machine "two_axis"
    zip_load,  # noqa: F401  load "zip"
)
from modelgen.registry import REGISTRY

__all__ = ["REGISTRY"]
