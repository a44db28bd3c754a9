"""`python -m aquasim.scene.catalogue`: build assets/ or draw the catalogue's contact sheet."""

from aquasim.scene.catalogue.build import main

main()
