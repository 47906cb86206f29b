"""artuga.core: the shared base every folder may import (and that imports no other artuga folder).

- errors.py: typed errors (ArtugaError, DataError, OutputError, UsageError) that carry their exit
  code; the command line turns them into one-line messages.
- io.py: atomic file and folder writes (temporary name, then rename).
- console.py: stderr messages, progress bars, the --quiet/--debug flags and --json output.
"""
