"""The kustomize bases of deploy/k8s/ (server, workers, sweep), checked offline.

A cluster is not reachable here, so `kubectl apply --dry-run=client` cannot run (it asks an API
server for the resource mapping). What can run: `kubectl kustomize` renders each base exactly as
`kubectl apply -k` would send it (generated ConfigMap names with their hash, references
rewritten). When kubectl is missing, the test says so and checks the resource files as written
(the ConfigMap reference then by its generator's name). Then the fields that matter:
  - the server: a StatefulSet of exactly one replica (one SQLite writer), its database directory
    on the claim, the config mounted where --config reads it, a listen port that the container
    port and the Service's target port agree on, lease only (threads = 0), and, because it
    listens on every address, TLS and a token file from mounted Secrets;
  - the workers (Deployment and the sweep's Indexed Job): --server is the Service's name and
    port, the CA and the token file are mounted, --threads is at most the CPU request, the
    sweep's pods end by themselves (--exit-when-idle) and completions equal parallelism;
  - the regression CronJob has the CA and a token file mounted too;
  - every pod runs as the image's non-root user 10001 without privilege escalation, and reads its
    Secrets through fsGroup 10001 with mode 0440 (the key and token files may not be readable by
    others, which the binaries refuse);
  - every flag the manifests pass is one the built binaries accept (their --help), so a renamed
    flag fails here, not in a cluster.

  k8s_manifests_test.py SOURCE_DIR SERVER_BIN WORKER_BIN
"""
import pathlib
import re
import shutil
import subprocess
import sys
import tomllib

import yaml

IMAGE_UID = 10001  # deploy/Containerfile's alicebench user


def fail(msg):
    print(f"k8s_manifests_test: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def render(base):
    """The documents of a kustomize base, rendered by kubectl when it can."""
    kubectl = shutil.which("kubectl")
    if kubectl:
        r = subprocess.run([kubectl, "kustomize", str(base)], capture_output=True, text=True)
        if r.returncode != 0:
            fail(f"kubectl kustomize {base}: {r.stderr.strip()}")
        return [d for d in yaml.safe_load_all(r.stdout) if d]
    docs = []
    k = yaml.safe_load((base / "kustomization.yaml").read_text())
    for res in k.get("resources", []):
        p = base / res
        if p.is_dir():
            docs += render(p)
        else:
            docs += [d for d in yaml.safe_load_all(p.read_text()) if d]
    for gen in k.get("configMapGenerator", []):
        data = {pathlib.Path(f).name: (base / f).read_text() for f in gen["files"]}
        docs.append({"apiVersion": "v1", "kind": "ConfigMap",
                     "metadata": {"name": gen["name"]}, "data": data})
    return docs


def one(docs, kind):
    found = [d for d in docs if d["kind"] == kind]
    if len(found) != 1:
        fail(f"expected one {kind}, got {len(found)}")
    return found[0]


def flags(args):
    """--name=value or --name value pairs of a container's args, as a dict."""
    out, i = {}, 0
    while i < len(args):
        a = args[i]
        if not a.startswith("--"):
            fail(f"unexpected argument {a!r} in {args}")
        if "=" in a:
            name, value = a[2:].split("=", 1)
        elif i + 1 < len(args) and not args[i + 1].startswith("--"):
            name, value = a[2:], args[i + 1]
            i += 1
        else:
            name, value = a[2:], ""
        out[name] = value
        i += 1
    return out


def accepted_flags(binary):
    r = subprocess.run([binary, "--help"], capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"{binary} --help exited {r.returncode}: {r.stderr.strip()}")
    return set(re.findall(r"--([a-z][a-z0-9-]*)", r.stdout))


def mounted(pod, path):
    """The volume of `pod` whose mount holds `path`, or fail."""
    c = pod["containers"][0]
    for m in c.get("volumeMounts", []):
        mp = m["mountPath"].rstrip("/")
        if path == mp or path.startswith(mp + "/"):
            volumes = [v for v in pod.get("volumes", []) if v["name"] == m["name"]]
            if volumes:
                return volumes[0]
            return {"name": m["name"]}  # a StatefulSet's volumeClaimTemplates entry
    fail(f"{path} is on no volume mount of container {c['name']}")


def check_security(kind, pod):
    sc = pod.get("securityContext", {})
    if not (sc.get("runAsNonRoot") and sc.get("runAsUser") == IMAGE_UID):
        fail(f"{kind}: pods must run as non-root user {IMAGE_UID}, got {sc}")
    # Secret files are root's; the user reads them through fsGroup, and the server and the CLI
    # refuse a key or token file that others may read (docs/security.md): mode 0440 at most.
    for v in pod.get("volumes", []):
        if "secret" in v:
            mode = v["secret"].get("defaultMode", 0o644)
            if mode & 0o007 or not mode & 0o040 or sc.get("fsGroup") != IMAGE_UID:
                fail(f"{kind}: Secret volume {v['name']} has mode {mode:o} with fsGroup "
                     f"{sc.get('fsGroup')}: it must be group-readable (0440) by fsGroup "
                     f"{IMAGE_UID} and not readable by others")
    for c in pod["containers"]:
        if c.get("securityContext", {}).get("allowPrivilegeEscalation") is not False:
            fail(f"{kind}: container {c['name']} must set allowPrivilegeEscalation: false")


def cpu_cores(q):
    q = str(q)
    return int(q[:-1]) / 1000 if q.endswith("m") else float(q)


def check_worker(kind, pod, service, worker_flags):
    check_security(kind, pod)
    c = pod["containers"][0]
    if c["command"] != ["alicebench-worker"]:
        fail(f"{kind}: command {c['command']}, expected alicebench-worker")
    f = flags(c.get("args", []))
    unknown = set(f) - worker_flags
    if unknown:
        fail(f"{kind}: alicebench-worker does not accept {sorted(unknown)}")
    want = f"{service['metadata']['name']}:{service['spec']['ports'][0]['port']}"
    if f.get("server") != want:
        fail(f"{kind}: --server={f.get('server')}, the Service is {want}")
    if "ca" not in f:
        fail(f"{kind}: no --ca: the server speaks TLS")
    mounted(pod, f["ca"])
    env = {e["name"]: e.get("value") for e in c.get("env", [])}
    if "ALICEBENCH_TOKEN_FILE" not in env:
        fail(f"{kind}: no ALICEBENCH_TOKEN_FILE: the server wants a work-role token")
    token_volume = mounted(pod, env["ALICEBENCH_TOKEN_FILE"])
    if "secret" not in token_volume:
        fail(f"{kind}: the token must come from a Secret, got {token_volume}")
    threads = int(f.get("threads", "0"))
    cpu = cpu_cores(c["resources"]["requests"]["cpu"])
    if not 1 <= threads <= cpu:
        fail(f"{kind}: --threads={threads} for a CPU request of {cpu}")
    return f


def main():
    src, server_bin, worker_bin = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3]
    k8s = src / "deploy/k8s"
    print("k8s_manifests_test: rendering with " +
          ("kubectl kustomize" if shutil.which("kubectl") else
           "the resource files as written (no kubectl on PATH)"))
    docs = render(k8s)
    kinds = sorted(d["kind"] for d in docs)
    if kinds != ["ConfigMap", "CronJob", "Deployment", "Service", "StatefulSet"]:
        fail(f"deploy/k8s renders {kinds}")

    # The server.
    sts, svc, cm = one(docs, "StatefulSet"), one(docs, "Service"), one(docs, "ConfigMap")
    if sts["spec"]["replicas"] != 1:
        fail(f"StatefulSet replicas {sts['spec']['replicas']}: the store has exactly one writer")
    pod = sts["spec"]["template"]["spec"]
    check_security("StatefulSet", pod)
    c = pod["containers"][0]
    f = flags(c["args"])
    unknown = set(f) - accepted_flags(server_bin)
    if unknown:
        fail(f"StatefulSet: alicebench-server does not accept {sorted(unknown)}")
    cfg_volume = mounted(pod, f["config"])
    if cfg_volume.get("configMap", {}).get("name") != cm["metadata"]["name"]:
        fail(f"the config volume names {cfg_volume}, the ConfigMap is {cm['metadata']['name']}")
    config = tomllib.loads(cm["data"][pathlib.Path(f["config"]).name])["server"]
    db_dir = str(pathlib.PurePosixPath(config["db"]).parent)
    claims = {t["metadata"]["name"] for t in sts["spec"]["volumeClaimTemplates"]}
    if mounted(pod, config["db"])["name"] not in claims:
        fail(f"the database {config['db']} is not on the claim {claims}")
    if not config.get("backup_dir", db_dir + "/backups").startswith(db_dir):
        fail(f"backup_dir {config['backup_dir']} is off the claim {db_dir}")
    if config.get("threads") != 0:
        fail(f"server threads {config.get('threads')}: the workers run the trials (lease only, 0)")
    host, port = config["listen"].rsplit(":", 1)
    ports = {p["name"]: p["containerPort"] for p in c["ports"]}
    if ports.get("grpc") != int(port):
        fail(f"containerPort {ports} but the config listens on {config['listen']}")
    if svc["spec"]["ports"][0]["targetPort"] not in ("grpc", int(port)):
        fail(f"the Service targets {svc['spec']['ports'][0]['targetPort']}")
    labels = sts["spec"]["template"]["metadata"]["labels"]
    if any(labels.get(k) != v for k, v in svc["spec"]["selector"].items()):
        fail(f"the Service selects {svc['spec']['selector']}, the server pods are {labels}")
    if host not in ("127.0.0.1", "localhost", "::1"):
        for flag in ("tls-cert", "tls-key", "tokens-file"):
            if flag not in f:
                fail(f"the server listens on {host} without --{flag}")
            if "secret" not in mounted(pod, f[flag]):
                fail(f"--{flag}={f[flag]} is not on a Secret volume")

    worker_flags = accepted_flags(worker_bin)
    dep = one(docs, "Deployment")
    check_worker("Deployment", dep["spec"]["template"]["spec"], svc, worker_flags)

    # The regression CronJob talks to the same server: TLS and a token file, both mounted.
    cron_pod = one(docs, "CronJob")["spec"]["jobTemplate"]["spec"]["template"]["spec"]
    check_security("CronJob", cron_pod)
    cron_env = {e["name"]: e.get("value") for e in cron_pod["containers"][0].get("env", [])}
    for var in ("ALICEBENCH_CA", "ALICEBENCH_TOKEN_FILE"):
        if var not in cron_env:
            fail(f"CronJob: no {var}: the server speaks TLS and wants a submit token")
        mounted(cron_pod, cron_env[var])

    sweep = render(k8s / "sweep")
    job = one(sweep, "Job")
    js = job["spec"]
    if js.get("completionMode") != "Indexed" or js["completions"] != js["parallelism"]:
        fail(f"sweep: an Indexed Job with completions = parallelism, got {js}")
    if js["template"]["spec"]["restartPolicy"] not in ("OnFailure", "Never"):
        fail("sweep: restartPolicy must be OnFailure or Never")
    wf = check_worker("sweep Job", js["template"]["spec"], svc, worker_flags)
    if int(wf.get("exit-when-idle", "0")) <= 0:
        fail("sweep: workers must end by themselves (--exit-when-idle SECONDS)")

    print(f"k8s_manifests_test: ok ({len(docs)} documents in deploy/k8s, the sweep's Job)")


if __name__ == "__main__":
    main()
