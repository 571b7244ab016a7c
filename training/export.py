"""`python -m training.export` in a clone: the shipped `stpotr.train.export` (as in docs/)."""

from stpotr.train.export import main

if __name__ == "__main__":
    main()
