"""The Kubernetes CronJob deploy/k8s/regress-cronjob.yaml, checked offline.

`kubectl create --dry-run=client` needs an API server even in client mode (it asks one for the
resource mapping and the OpenAPI schema), so it cannot run here; this checks the fields that
matter with a YAML parser instead, and against the systemd units of the same schedule:
  - a batch/v1 CronJob whose schedule is the timer's OnCalendar time, pinned to UTC;
  - concurrencyPolicy Forbid; startingDeadlineSeconds set, positive, and short enough that a
    late start stays in the UTC day of its trigger (the @daily slot);
  - the container's command is the systemd service's ExecStart with %i the suite;
  - pods never restart in place (a retry is a new pod, naming the same slot).

  k8s_cronjob_test.py SOURCE_DIR
"""
import pathlib
import re
import sys

import yaml

SECONDS_PER_DAY = 86400


def fail(msg):
    print(f"k8s_cronjob_test: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def unit_value(path, key):
    values = [line.split("=", 1)[1] for line in path.read_text().splitlines()
              if line.startswith(key + "=")]
    if len(values) != 1:
        fail(f"{path}: expected one {key}=, got {values}")
    return values[0]


def main():
    src = pathlib.Path(sys.argv[1])
    manifest = src / "deploy/k8s/regress-cronjob.yaml"
    docs = list(yaml.safe_load_all(manifest.read_text()))
    if len(docs) != 1:
        fail(f"{manifest}: expected one document, got {len(docs)}")
    cj = docs[0]
    if (cj.get("apiVersion"), cj.get("kind")) != ("batch/v1", "CronJob"):
        fail(f"not a batch/v1 CronJob: {cj.get('apiVersion')} {cj.get('kind')}")
    spec = cj["spec"]

    # The timer's OnCalendar= is "*-*-* HH:MM:SS UTC"; the CronJob must fire at the same time.
    on_calendar = unit_value(src / "deploy/systemd/alicebench-regress@.timer.in", "OnCalendar")
    m = re.fullmatch(r"\*-\*-\* (\d\d):(\d\d):00 UTC", on_calendar)
    if not m:
        fail(f"the timer's OnCalendar={on_calendar} is not a daily UTC time this test knows")
    hour, minute = int(m.group(1)), int(m.group(2))
    if spec.get("schedule") != f"{minute} {hour} * * *":
        fail(f"schedule {spec.get('schedule')!r} is not the timer's {on_calendar}")
    if spec.get("timeZone") not in ("Etc/UTC", "UTC"):
        fail(f"timeZone {spec.get('timeZone')!r}: the schedule must be UTC like the slot")

    if spec.get("concurrencyPolicy") != "Forbid":
        fail(f"concurrencyPolicy {spec.get('concurrencyPolicy')!r}, not Forbid")
    deadline = spec.get("startingDeadlineSeconds")
    if not isinstance(deadline, int) or deadline <= 0:
        fail(f"startingDeadlineSeconds {deadline!r}: set a positive number")
    trigger = hour * 3600 + minute * 60
    if trigger + deadline >= SECONDS_PER_DAY:
        fail(f"startingDeadlineSeconds {deadline} lets a start at {hour:02}:{minute:02} UTC "
             "slip into the next UTC day, the next slot")

    pod = spec["jobTemplate"]["spec"]["template"]["spec"]
    if pod.get("restartPolicy") != "Never":
        fail(f"restartPolicy {pod.get('restartPolicy')!r}, not Never")
    containers = pod.get("containers", [])
    if len(containers) != 1:
        fail(f"expected one container, got {len(containers)}")
    command = containers[0].get("command")
    exec_start = unit_value(src / "deploy/systemd/alicebench-regress@.service.in", "ExecStart")
    words = exec_start.split()
    if not words[0].startswith("@ALICEBENCH_UNIT_BINDIR@/"):
        fail(f"the service's ExecStart={exec_start} does not start with the bindir")
    suite = command[command.index("--suite") + 1] if command and "--suite" in command else None
    expected = [words[0].split("/")[-1]] + [suite if w == "%i" else w for w in words[1:]]
    if command != expected:
        fail(f"command {command} is not the systemd service's {expected}")
    if not suite or not re.fullmatch(r"[A-Za-z0-9._-]+", suite):
        fail(f"suite {suite!r}")
    env = {e["name"]: e.get("value") for e in containers[0].get("env", [])}
    if not env.get("ALICEBENCH_SERVER"):
        fail("the container sets no ALICEBENCH_SERVER (the client's server address)")
    print(f"k8s_cronjob_test: ok: {cj['metadata']['name']}: {spec['schedule']} "
          f"{spec['timeZone']}, Forbid, deadline {deadline} s, {' '.join(command)}")


if __name__ == "__main__":
    main()
