import os
import signal
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

# A shell that starts `make test` in the background (`cmd &` in a script) hands it SIGINT
# ignored, and every process it starts inherits that: the Ctrl-C tests would then wait for an
# interrupt that never comes. Python's own handler here; children it starts get the default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

DATA = Path(__file__).parent / "data"


@pytest.fixture
def example_y_path() -> Path:
    return DATA / "example-y.json"
