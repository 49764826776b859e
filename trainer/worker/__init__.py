"""`dapper worker`: runs the DAPPER loop of every running experiment in the database, one at a time.

The worker is a thin adapter between the loop and the database: it claims an experiment (``claims``), trains
the reference clip if there is none (``reference``), gives the loop an annotator whose queries and answers go
through the database (``annotator``), publishes phase, progress and ETA (``progress``), and copies each finished
iteration and the archive's policies into their tables (``mirror``). The loop's run directory lives in the media
folder, so after ``kill -9`` the next worker resumes the run where the loop's own files say it stopped (redone
iterations reproduce the same queries, whose stored rows and labels are kept). A pause or stop is seen at the
next progress report; the interrupted iteration is redone on resume. A study experiment runs no loop: its grid,
clips and queries (``study``) resume the same way.
"""

from trainer.worker.progress import Interrupted
from trainer.worker.worker import Worker

__all__ = ["Interrupted", "Worker"]
