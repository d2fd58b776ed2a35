"""`python -m hcrmp_data.sim.networks` rebuilds the shipped networks."""

from hcrmp_data.sim.networks import main

main()
