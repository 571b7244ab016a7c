"""`python -m training.calibrate` in a clone: the shipped `stpotr.train.calibrate` (as in docs/)."""

from stpotr.train.calibrate import main

if __name__ == "__main__":
    main()
