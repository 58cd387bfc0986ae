"""What a user got wrong, as one line: the errors a command reports without a traceback.

The ``plnet`` command line (:mod:`plnet_plugin.cli`) reports these exceptions as
``plnet <command>: error: <message>``; library code that has to say an error in one line (a
training process of the demo, a batch that could not be loaded) uses :func:`error_line` too.
"""

from __future__ import annotations

import os

#: exceptions reported as one line (a user's input, file or setting is wrong)
USER_ERRORS = (ValueError, OSError, ImportError)
#: optional dependency -> the extra that installs it
EXTRAS = {"onnx": "export", "onnxruntime": "export", "onnxscript": "export", "matplotlib": "plots",
          "h5py": "nyu", "scipy": "nyu", "tensorboard": "tensorboard"}


def debug() -> bool:
    """Whether ``PLNET_DEBUG`` asks for tracebacks."""
    return os.environ.get("PLNET_DEBUG", "") not in ("", "0")


def error_line(exc: BaseException) -> str:
    """An exception as one line: whitespace collapsed, a missing optional package names its extra,
    and of an error re-raised from a DataLoader worker (whose message carries the worker's
    traceback) only the original error is kept."""
    text = str(exc)
    if "Original Traceback" in text:
        last = [line.strip() for line in text.splitlines() if line.strip()][-1]
        name, _, message = last.partition(": ")
        text = message if message and "." in name and " " not in name else last
    text = " ".join(text.split()) or type(exc).__name__
    if isinstance(exc, ImportError) and exc.name:
        extra = EXTRAS.get(exc.name.split(".")[0])
        if extra:
            text += f" (install it with: pip install 'plnet-plugin[{extra}]')"
    return text
