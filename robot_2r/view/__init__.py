"""The browser view: a live page of a run (``robot-2r-sim --view``) and a bag player
(``robot-2r-view BAG``), served by viser (docs/design.md section 13)."""
from robot_2r.view.live import ViewSettings

__all__ = ['ViewSettings']
