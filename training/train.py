"""`python -m training.train` in a clone: the shipped `stpotr.train.train` (as in docs/)."""

from stpotr.train.train import main

if __name__ == "__main__":
    main()
