"""Paper §3.4 outcome extraction: humanoid, retargeting, simulation, contact descriptors, window labels."""
