"""Type stubs of the native module ``navfuse._navfuse`` (Rust, PyO3). Use the functions of
``navfuse`` instead; these are its building blocks."""

from typing import List, Optional, Tuple

__version__: str

class NavfuseError(Exception):
    """A navfuse error; ``str(e)`` is the CLI's one-line message."""

Columns = List[Tuple[str, bytes]]

def load_text(path: str) -> Tuple[str, List[str]]: ...
def check(text: str, anchor: str, overrides_json: Optional[str] = None) -> str: ...
def set_data_dir(dir: str) -> None: ...
def to_json(text: str, anchor: str) -> str: ...
Tables = List[Tuple[str, bytes, int]]

def run(
    text: str,
    anchor: str,
    out_dir: Optional[str] = None,
    gnss_outages: Optional[str] = None,
    record_updates: bool = True,
    tables: Optional[Tables] = None,
    keep_solution: bool = True,
) -> Tuple[str, Optional[Tuple[List[str], Columns]], Optional[Columns]]: ...
def read_csv(path: str) -> Columns: ...
def read_table(path: str) -> Tuple[bytes, int]: ...
def default_simulation() -> str: ...
def simulate(
    out_dir: str,
    config_text: Optional[str] = None,
    config_name: Optional[str] = None,
    seed: Optional[int] = None,
    force: bool = False,
) -> str: ...
def eval(
    solution: str,
    reference: Optional[str] = None,
    scenario: Optional[str] = None,
    allow_partial: bool = False,
) -> Tuple[str, List[str]]: ...
