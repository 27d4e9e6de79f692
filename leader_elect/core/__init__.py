"""The pure core: the update law, excitation designs, topology, scenarios, the member state
machine and the wire codec. No sockets, clocks or files: what makes exact replay, fast
simulation and fearless tests possible."""
