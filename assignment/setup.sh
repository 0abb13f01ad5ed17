#!/usr/bin/env bash
# Gradescope's image setup for the parallax-method assignment (docs/assignment.md,
# "Gradescope"): runs once, as root, when the autograder image is built. Installs what
# moderngl (EGL, llvmpipe), Mitsuba and pymeshlab need, the pom-study wheel from the
# autograder's zip, and traces the grading suite's truth into /autograder/cache by grading
# the template once, so that each submission is graded in seconds.
set -euo pipefail
apt-get install -y python3-pip python3-venv libegl1 libgl1 libgles2 libllvm19
python3 -m pip install /autograder/source/*.whl
POM_STUDY_CACHE=/autograder/cache python3 -m study.cli grade /autograder/source/method.glsl \
    --out /tmp/warm-grade >/dev/null
