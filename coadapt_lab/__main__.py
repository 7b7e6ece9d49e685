"""`python -m coadapt_lab`: the same command line as `coadapt-lab`."""

from coadapt_lab.cli import main

main()
