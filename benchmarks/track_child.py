"""A child process for the memory benchmark: open a session and ``track_session`` its first
frames, storing nothing (the session file is not touched).

    python -m benchmarks.track_child SESSION --particles 500 --seed 0 --max-frames 600
"""

from __future__ import annotations

import argparse


def main(argv=None) -> None:
    from taichitrack.filter.run import track_session
    from taichitrack.filter.settings import TrackSettings
    from taichitrack.session import Session

    ap = argparse.ArgumentParser(description="track the first frames of a session, store nothing")
    ap.add_argument("session")
    ap.add_argument("--particles", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-frames", type=int, default=None)
    a = ap.parse_args(argv)
    with Session.open(a.session) as s:
        res = track_session(s, TrackSettings(particles=a.particles, seed=a.seed),
                            progress=False, max_frames=a.max_frames)
    print(f"{res.states.shape[0]} frames in {res.elapsed_s:.2f} s")


if __name__ == "__main__":
    main()
