# Copyright 2026 halfcar maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""hinf_node: the H-infinity controller, served by the shared ControllerNode."""

import os
import sys

# One BLAS thread, as `halfcar run` has (halfcar_bringup.cli): the design's LAPACK calls and the
# per-step products then give the same bits here, so the bag is halfcar run's byte for byte.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

from halfcar_controller import controller_node  # noqa: E402

CONTROLLER = 'hinf'
"""Registry name of the controller this executable runs."""


def main(args=None):
    """Run ControllerNode('hinf') until Ctrl-C."""
    return controller_node.main(args, controller=CONTROLLER)


if __name__ == '__main__':
    sys.exit(main())
