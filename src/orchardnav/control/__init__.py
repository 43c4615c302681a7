"""Path-tracking controllers and the steering -> tracks mapping.

Importing the package registers every controller in ``control.registry.CONTROLLERS``:
``stanley``, ``improved`` (control/stanley.py), ``pure-pursuit`` (control/pure_pursuit.py)
and ``mpc`` (control/mpc.py, needs ``osqp``: ``pip install 'orchardnav[peers]'``).
"""

from orchardnav.control import mpc, pure_pursuit  # noqa: F401  (register the peers)
