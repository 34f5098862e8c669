"""One flight: references, the step loop (``simulate``), its Trace, its Summary metrics."""
