"""Prints ``{case: hex}`` (one JSON object) of rclpy's serialize_message for
every golden case.

Run in a subprocess by test_golden_cdr.py with glibc's ``MALLOC_PERTURB_``
set, which fills each fresh malloc block with a known byte: the bytes rmw
does not write (CDR padding, trailing slack) then show that byte instead of
leftovers, and two runs with different fill bytes reveal exactly which bytes
rmw wrote.
"""

import json

from rclpy.serialization import serialize_message

from golden_cases import CASES

if __name__ == "__main__":
    print(json.dumps({name: serialize_message(make()).hex() for name, make in CASES.items()}))
