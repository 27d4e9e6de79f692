"""Errors that name what is wrong, where, and which rule it breaks.

A user who feeds us a bad scenario or bad parameters must get one line that
says the file, the member and the rule: never a traceback.
"""

from __future__ import annotations


class ParameterError(ValueError):
    """A member parameter or a communication structure breaks a rule of the paper."""

    def __init__(self, rule: str, member: str | None = None, when: int | None = None) -> None:
        self.rule = rule
        self.member = member
        self.when = when
        super().__init__(self._text())

    def _text(self) -> str:
        parts = []
        if self.member is not None:
            parts.append(f"member {self.member!r}")
        if self.when is not None:
            parts.append(f"at t = {self.when}")
        prefix = " ".join(parts)
        return f"{prefix}: {self.rule}" if prefix else self.rule


class ScenarioError(ValueError):
    """A scenario file cannot be used; the message names the file."""

    def __init__(self, path: str, detail: str) -> None:
        self.path = path
        self.detail = detail
        super().__init__(f"{path}: {detail}")
