"""The conventions every package of the project follows, in code: one exception root
(:mod:`conventions.errors`), one command-line scaffold (:mod:`conventions.cli`), durable and
atomic file writing with SHA-256 checksums (:mod:`conventions.files`) and one spelling of the
format marker that heads every file format the project writes (:mod:`conventions.formats`).

This package uses only the standard library and imports none of the project's packages, so that
``model``, ``stimuli``, ``study_app`` and ``analysis`` may all import it without breaking the
import rules (``tests/test_project_imports.py``).
"""
