"""File input/output: the project's protobuf schemas, MCAP files and crash-safe writes."""

from adamorph.io.atomic import OutputPathError, atomic_output, refuse_overwriting_inputs
from adamorph.io.mcap_human import MCAPFormatError, read_human_mcap, summarize_mcap, write_human_mcap

__all__ = [
    "MCAPFormatError",
    "OutputPathError",
    "atomic_output",
    "read_human_mcap",
    "refuse_overwriting_inputs",
    "summarize_mcap",
    "write_human_mcap",
]
