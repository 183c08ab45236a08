"""What the vehicle measures: sensor sets and their noise, recordings from files, and the description of a crossing."""
