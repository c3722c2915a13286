# SPDX-License-Identifier: BSD-3-Clause
"""The one exception type that means "the input is wrong", not "the code is wrong".

Commands turn it into a single line on stderr and a non-zero exit; nodes log it
once and keep running.  Its message always names the file, topic or parameter.
"""


class InputError(Exception):
    """Bad user input: a file, directory, topic or parameter that cannot be used.

    ``camera`` names the camera whose input it was, when there is one, so that a node
    can tell which topic to blame without reading the message.
    """

    def __init__(self, message: str, *, camera: str | None = None):
        super().__init__(message)
        self.camera = camera
