"""`python -m livedance` runs the command line."""

from livedance.cli import main

raise SystemExit(main())
