"""The simulated ArTuga sensor rig behind `artuga synth`."""
