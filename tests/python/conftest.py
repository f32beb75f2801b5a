"""Fixtures shared by the Python tests."""
import signal

import pytest


@pytest.fixture
def python_sigint():
    """Python's own SIGINT handler for the test's duration, restored after. Python keeps
    SIGINT ignored when it starts as a background job of a non-interactive shell (as CI
    may start it); then neither a real SIGINT nor `_thread.interrupt_main` reaches the
    code under test. A notebook kernel or a terminal handles SIGINT."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)
