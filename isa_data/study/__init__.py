"""Studies: ISA samples mapped over a parameter grid, run on dask, archived as NetCDF.

- :mod:`.definition`: the TOML definition (:func:`load_study`).
- :mod:`.seeds`: each member's random stream from the root seed and its sweep position.
- :mod:`.calibrate`: ``target_pvr`` for a requested 3D air void content (:func:`calibrate`).
- :mod:`.runner`: running missing members, resumably (:func:`run_study`, :func:`study_status`).
- :mod:`.archive`: the archive as one lazy Dataset (:func:`open_study`, :func:`aggregate`).
- :mod:`.figures`: the papers' figures and tables from a study (:func:`write_figures`).
"""

from __future__ import annotations

from .archive import aggregate, open_member, open_study
from .calibrate import Calibration, calibrate
from .definition import Member, Study, load_study
from .runner import RunReport, StudyStatus, run_study, study_status
from .seeds import member_seed

__all__ = [
    "Calibration",
    "Member",
    "RunReport",
    "Study",
    "StudyStatus",
    "aggregate",
    "calibrate",
    "load_study",
    "member_seed",
    "open_member",
    "open_study",
    "run_study",
    "study_status",
]
