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

"""policy_node: the policy controller, served by the shared ControllerNode."""

import sys

from halfcar_controller import controller_node

CONTROLLER = 'policy'
"""Registry name of the controller this executable runs."""


def main(args=None):
    """Run ControllerNode('policy') until Ctrl-C."""
    return controller_node.main(args, controller=CONTROLLER)


if __name__ == '__main__':
    sys.exit(main())
