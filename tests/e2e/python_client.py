#!/usr/bin/python3
"""A second, independent client of the alicebench service (run by python_client_test).

Uses Debian's python3-grpcio and python3-protobuf with stubs generated at test time from the
project's protos (Debian's protoc and grpc_python_plugin: the protoc bundled with
python3-grpc-tools is 3.5 and rejects proto3 `optional`). Nothing here shares code with the C++
client: the spec is built from a dict with protobuf's own JSON mapping, the health check and
the reflection listing are called with hand-encoded bytes (Debian ships no grpc_health or
grpc_reflection modules), and the curve is checked against numpy's median of the per-trial
final values.

Usage: python_client.py --address HOST:PORT --proto-dir DIR --work DIR
Exit status 0 when every check passes; an AssertionError (exit 1) names the first failure.
"""
import argparse
import os
import subprocess
import sys
import time

DEADLINE = 30.0  # seconds, on every call


def generate_stubs(proto_dir, out_dir):
    protos = [os.path.join(proto_dir, "alicebench", "v1", f)
              for f in ("spec.proto", "rpc_status.proto", "service.proto")]
    cmd = ["protoc", "-I", proto_dir, "--python_out=" + out_dir, "--grpc_python_out=" + out_dir,
           "--plugin=protoc-gen-grpc_python=/usr/bin/grpc_python_plugin"] + protos
    subprocess.run(cmd, check=True)
    sys.path.insert(0, out_dir)


def read_varint(buf, i):
    shift = result = 0
    while True:
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, i
        shift += 7


def fields(buf):
    """(field number, wire type, value) of a serialised message; value is int or bytes."""
    i, out = 0, []
    while i < len(buf):
        key, i = read_varint(buf, i)
        num, wt = key >> 3, key & 7
        if wt == 0:
            v, i = read_varint(buf, i)
        elif wt == 2:
            n, i = read_varint(buf, i)
            v, i = buf[i:i + n], i + n
        elif wt == 1:
            v, i = buf[i:i + 8], i + 8
        elif wt == 5:
            v, i = buf[i:i + 4], i + 4
        else:
            raise ValueError("wire type %d" % wt)
        out.append((num, wt, v))
    return out


def health(channel):
    check = channel.unary_unary("/grpc.health.v1.Health/Check",
                                request_serializer=lambda b: b, response_deserializer=lambda b: b)
    resp = check(b"", timeout=DEADLINE)  # HealthCheckRequest{service: ""}
    status = dict((n, v) for n, _, v in fields(resp)).get(1, 0)
    return {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}[status]


def reflection_services(channel):
    info = channel.stream_stream(
        "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
        request_serializer=lambda b: b, response_deserializer=lambda b: b)
    # ServerReflectionRequest{list_services: ""} (field 7, a string).
    responses = info(iter([b"\x3a\x00"]), timeout=DEADLINE)
    names = []
    for resp in responses:
        for num, _, v in fields(resp):
            if num == 6:  # list_services_response
                for n2, _, service in fields(v):
                    if n2 == 1:
                        names += [s.decode() for n3, _, s in fields(service) if n3 == 1]
    return names


def error_details(err, rpc_status_pb2):
    """(reason, field) from the grpc-status-details-bin trailer (google.rpc.Status)."""
    for key, value in err.trailing_metadata() or ():
        if key == "grpc-status-details-bin":
            st = rpc_status_pb2.RpcStatus()
            st.ParseFromString(value)
            reason = field = ""
            for any_ in st.details:
                if any_.type_url == "type.googleapis.com/google.rpc.ErrorInfo":
                    info = rpc_status_pb2.ErrorInfo()
                    info.ParseFromString(any_.value)
                    reason = info.reason
                elif any_.type_url == "type.googleapis.com/google.rpc.BadRequest":
                    bad = rpc_status_pb2.BadRequest()
                    bad.ParseFromString(any_.value)
                    field = bad.field_violations[0].field
            assert st.code == err.code().value[0], (st.code, err.code())
            return reason, field
    return "", ""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--address", required=True)
    ap.add_argument("--proto-dir", required=True)
    ap.add_argument("--work", required=True)
    args = ap.parse_args()

    generate_stubs(args.proto_dir, args.work)
    import grpc
    import numpy as np
    from google.protobuf import json_format
    from alicebench.v1 import rpc_status_pb2, service_pb2, service_pb2_grpc, spec_pb2

    channel = grpc.insecure_channel(args.address)
    assert health(channel) == "SERVING"
    services = reflection_services(channel)
    for s in ("alicebench.v1.Jobs", "alicebench.v1.Results", "alicebench.v1.Admin"):
        assert s in services, (s, services)
    print("health SERVING; reflection lists", ", ".join(sorted(services)))

    jobs = service_pb2_grpc.JobsStub(channel)
    results = service_pb2_grpc.ResultsStub(channel)

    spec = json_format.ParseDict({
        "name": "python-client",
        "horizon": 100,
        "trials": 16,
        "seed": 4242,
        "system": {
            "A": {"rows": 3, "cols": 3,
                  "data": [1.01, 0.01, 0, 0.01, 1.01, 0.01, 0, 0.01, 1.01]},
            "B": {"rows": 3, "cols": 3, "data": [1, 0, 0, 0, 1, 0, 0, 0, 1]},
        },
        "disturbance": {"sigma": [1, 1, 1]},
        "cost": {"convention": "ALICE", "eta": 10, "beta": 1},
        "algorithms": [{"label": "alice", "alice": {}}, {"label": "optimal", "optimal": {}}],
    }, spec_pb2.ExperimentSpec())
    req = service_pb2.CreateJobRequest(spec=spec, request_id="python-client")
    req.labels["client"] = "python"
    job = jobs.CreateJob(req, timeout=DEADLINE)
    again = jobs.CreateJob(req, timeout=DEADLINE)
    assert again.name == job.name, (again.name, job.name)
    print("created", job.name)

    deadline = time.time() + 120
    while True:
        w = jobs.WaitJob(service_pb2.WaitJobRequest(name=job.name, timeout={"seconds": 10}),
                         timeout=DEADLINE)
        if w.state in (service_pb2.Job.SUCCEEDED, service_pb2.Job.FAILED,
                       service_pb2.Job.CANCELLED):
            break
        assert time.time() < deadline, "job did not finish"
    assert w.state == service_pb2.Job.SUCCEEDED, service_pb2.Job.State.Name(w.state)
    assert w.progress.trials_done == 32, w.progress.trials_done

    curves = results.GetCurves(service_pb2.GetCurvesRequest(
        job=job.name, metric=service_pb2.REGRET_PATH, quantiles=[0.5], at=[100]),
        timeout=DEADLINE)
    assert len(curves.curves) == 2
    finals = {}
    page = service_pb2.ListTrialsRequest(job=job.name, page_size=7)
    while True:
        r = results.ListTrials(page, timeout=DEADLINE)
        for t in r.trials:
            finals.setdefault(t.algorithm, []).append(t.final_regret_path)
        if not r.next_page_token:
            break
        page.page_token = r.next_page_token
    for c in curves.curves:
        vals = np.array(finals[c.label])
        assert len(vals) == 16 == c.trials, (c.label, len(vals), c.trials)
        med = float(np.median(vals))
        got = c.quantiles[0].values[0]
        assert abs(med - got) <= 1e-9 * max(1.0, abs(med)), (c.label, med, got)
        print("%s: median final regret %.6g (numpy %.6g), contract knows_A=%s"
              % (c.label, got, med, c.contract.knows_A))
    assert [c.contract.knows_A for c in curves.curves] == [False, True]

    trial = results.GetTrial(service_pb2.GetTrialRequest(job=job.name, algorithm="alice", trial=5),
                             timeout=DEADLINE)
    regret = trial.cum_cost[-1] - trial.cum_comparator_cost[-1]
    assert regret == trial.summary.final_regret_path, (regret, trial.summary.final_regret_path)

    # Errors decode as google.rpc.Status with ErrorInfo / BadRequest.
    try:
        jobs.GetJob(service_pb2.GetJobRequest(name="jobs/job-0000000000000000"), timeout=DEADLINE)
        raise AssertionError("GetJob of an unknown job succeeded")
    except grpc.RpcError as e:
        assert e.code() == grpc.StatusCode.NOT_FOUND, e.code()
        assert error_details(e, rpc_status_pb2)[0] == "JOB_NOT_FOUND"
    bad = service_pb2.CreateJobRequest()
    bad.spec_text.text = b"horizon = 10\n[system]\nA = [[1.0, 2.0]]\n"
    try:
        jobs.CreateJob(bad, timeout=DEADLINE)
        raise AssertionError("a bad spec was accepted")
    except grpc.RpcError as e:
        assert e.code() == grpc.StatusCode.INVALID_ARGUMENT, e.code()
        reason, field = error_details(e, rpc_status_pb2)
        assert reason == "INVALID_SPEC" and field.startswith("spec_text"), (reason, field)
        print("errors: NOT_FOUND JOB_NOT_FOUND; INVALID_ARGUMENT %s %s" % (reason, field))
    assert health(channel) == "SERVING"
    print("python client: all checks passed")


if __name__ == "__main__":
    main()
