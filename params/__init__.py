"""Every tunable of the project, declared once, with typed per-group values built from the table.

``params`` imports nothing but the standard library: guidance, the companion and the simulator all
depend on it, and it depends on none of them.
"""

from params._companion import FailsafeParams, OutputParams, SecurityParams, ServiceParams
from params._guidance import ManeuveringParams, NsbParams, SupervisorParams
from params.definitions import PARAMS, by_name
from params.files import ParamFileError, format_parm, read_parm, write_parm
from params.protocol import ParamReport, ParamServer, SetOutcome
from params.spec import (
    GROUP_PREFIXES,
    MAX_NAME_LENGTH,
    ParamError,
    ParamRule,
    ParamSpec,
    ParamType,
    UnknownParamError,
)
from params.values import ParamValues, param, param_names
from params.vessels import DEFAULT_VESSEL, VESSELS, VesselProfile, vessel

__all__ = [
    "DEFAULT_VESSEL",
    "GROUP_PREFIXES",
    "MAX_NAME_LENGTH",
    "PARAMS",
    "VESSELS",
    "FailsafeParams",
    "ManeuveringParams",
    "NsbParams",
    "OutputParams",
    "ParamError",
    "ParamFileError",
    "ParamReport",
    "ParamRule",
    "ParamServer",
    "ParamSpec",
    "ParamType",
    "ParamValues",
    "SecurityParams",
    "ServiceParams",
    "SetOutcome",
    "SupervisorParams",
    "UnknownParamError",
    "VesselProfile",
    "by_name",
    "format_parm",
    "param",
    "param_names",
    "read_parm",
    "vessel",
    "write_parm",
]
