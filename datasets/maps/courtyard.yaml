# A map_server map (trinary) of an 8 x 8 m courtyard: walls, a block, a pillar; the README plans on it.
image: courtyard.pgm
resolution: 0.05
origin: [-1.0, -2.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
