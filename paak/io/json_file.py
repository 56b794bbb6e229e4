"""Reading a JSON input file with the one-line error every reader gives."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from paak.errors import InputError


def read_json(path: str | Path) -> Any:
    """The parsed content of a JSON file; InputError naming the file when it is missing or unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(path, f"not a readable JSON file ({error})") from None
