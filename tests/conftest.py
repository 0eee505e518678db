"""Shared fixtures: the single-contact driver of the kernel tests, and ``failing``, which
makes output files fail (tests/cli/test_faults.py, tests/outputs/test_vtk.py).

Taichi is initialised lazily (inside the fixture, not at import), so test modules
that never touch the kernels do not pay for it or depend on its settings.
"""

import errno
import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def single_contact_driver():
    """``get(model_name, **options) -> SingleContact``, built once per model and options per test
    run (options: ModelConfig.for_model's, e.g. ``tangential_history="algorithm-3.1"``).

    Building a ContactModel/SingleContact and compiling its kernels costs about a
    second each, so every test module shares these. The pair constants live in
    the driver's fields: call ``set_pair`` before each use.
    """
    from epdem.kernels import runtime

    runtime.init()  # cpu, f64 (the defaults)
    from epdem.kernels.contact_model import ContactModel, ModelConfig
    from epdem.kernels.single_contact import SingleContact

    cache = {}

    def get(name, **options):
        key = (name, tuple(sorted(options.items())))
        if key not in cache:
            cache[key] = SingleContact(ContactModel(ModelConfig.for_model(name, **options)))
        return cache[key]

    return get


class FailAfter:
    """A file that takes ``budget`` more bytes, then fails every write with ``err``."""

    def __init__(self, fh, budget: int, err: int):
        self._fh, self._budget, self._err = fh, budget, err

    def write(self, data) -> int:
        data = bytes(data)
        take = max(0, min(len(data), self._budget))
        if take:
            self._fh.write(data[:take])
            self._budget -= take
        if take < len(data):
            raise OSError(self._err, os.strerror(self._err))
        return take

    def __getattr__(self, name):
        return getattr(self._fh, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._fh.close()


@pytest.fixture
def failing(monkeypatch):
    """``failing(*names, after=0, skip=0, err=ENOSPC)``: output files of these names (their
    temporaries included) take ``after`` bytes and then fail with ``err``; the first ``skip`` of
    them are written normally. Each call adds a rule."""
    from epdem import output_file

    real = output_file.open_for_writing
    rules = []

    def open_for_writing(path):
        fh = real(path)
        name = Path(path).name
        name = name[: -len(".tmp")] if name.endswith(".tmp") else name
        for rule in rules:
            if name in rule["names"]:
                rule["opened"] += 1
                return fh if rule["opened"] <= rule["skip"] else FailAfter(fh, rule["after"], rule["err"])
        return fh

    def arm(*names, after=0, skip=0, err=errno.ENOSPC):
        rules.append(dict(names=names, after=after, skip=skip, err=err, opened=0))
        monkeypatch.setattr(output_file, "open_for_writing", open_for_writing)

    return arm
