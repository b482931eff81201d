"""Parameters of the apparatus and of the payload.

Everything is a frozen dataclass in SI units. ``Apparatus.reference()`` is the reference apparatus R1 of
``physics.md`` §1.2 (ASSUMED numbers: the hardware ones are unpublished). A TOML file holds the same tables
and keys as the dataclasses (see ``Apparatus.from_toml``); every key is optional and defaults to R1.

The payload is described by ``Payload``: rigid, or a pendulum of given *floating* frequency (the frequency of
the pendulum with the pad detached from the arm and floating on the air bearing, physics.md §2 item 3),
locked at an angle or free. The pendulum length follows from that frequency by the recoil formula

    omega_f**2 = (g / l) * (1 + m / M_eff),   1 / M_eff = 1 / M_p + d**2 / I_p     (physics.md §2, item 3)

with d the moment arm of the swing line about the pad CG (d = pivot offset along the pad axis).
"""

from .apparatus import Apparatus
from .payload import Payload
from .sections import GRAVITY, PAPER_FREQUENCY_RANGE_HZ, Beam, Hub, Pad, Pendulum, Range, Sensors, Timing
from .sections import read_toml as read_toml  # the TOML reader campaigns share (not in __all__)

__all__ = [
    "GRAVITY",
    "PAPER_FREQUENCY_RANGE_HZ",
    "Apparatus",
    "Beam",
    "Hub",
    "Pad",
    "Payload",
    "Pendulum",
    "Range",
    "Sensors",
    "Timing",
]
