"""What a run leaves: journal, session inputs, rerun recording, review and its pictures."""

from runtime.records.rerun_allocator import give_freed_memory_back

give_freed_memory_back()  # before any module of this package imports rerun
