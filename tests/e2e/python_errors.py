#!/usr/bin/python3
"""Every refusal of a bad or hostile spec, as a default Python client sees it (python_errors_test).

For each file of the MANIFESTs given, the file's bytes are sent to CreateJob as spec_text with
Debian's python3-grpcio and its default channel options (so gRPC's default 8 KiB limit on
received metadata applies), and the refusal must:
- carry the MANIFEST's code (not RESOURCE_EXHAUSTED "metadata size exceeds limit");
- have grpc-status-details-bin decode as google.rpc.Status with python3-protobuf, whose ErrorInfo
  and BadRequest details decode too (protobuf refuses a string field that is not UTF-8), and name
  a field that starts with the MANIFEST's;
- fit, message and trailers together, in 8 KiB.

Usage: python_errors.py --address HOST:PORT --proto-dir DIR --work DIR CORPUS_DIR...
Exit status 0 when every check passes; otherwise the failures are listed and the status is 1.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from python_client import generate_stubs  # noqa: E402  (the same stubs, made the same way)

DEADLINE = 30.0  # seconds, on every call
METADATA_LIMIT = 8 * 1024  # gRPC's default GRPC_ARG_MAX_METADATA_SIZE


def manifest(corpus):
    out = []
    with open(os.path.join(corpus, "MANIFEST"), encoding="utf-8") as f:
        for line in f:
            line = line.split("#", 1)[0].split()
            if not line:
                continue
            assert len(line) == 3, line
            out.append(tuple(line))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--address", required=True)
    ap.add_argument("--proto-dir", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("corpus", nargs="+")
    args = ap.parse_args()

    generate_stubs(args.proto_dir, args.work)
    import grpc
    from alicebench.v1 import rpc_status_pb2, service_pb2, service_pb2_grpc

    channel = grpc.insecure_channel(args.address)  # default options
    stub = service_pb2_grpc.JobsStub(channel)
    failures, checked, largest = [], 0, (0, "")
    for corpus in args.corpus:
        for name, code, field in manifest(corpus):
            with open(os.path.join(corpus, name), "rb") as f:
                text = f.read()
            req = service_pb2.CreateJobRequest()
            req.spec_text.text = text
            req.spec_text.format = (service_pb2.SpecText.JSON if name.endswith(".json")
                                    else service_pb2.SpecText.TOML)
            checked += 1
            try:
                stub.CreateJob(req, timeout=DEADLINE)
                failures.append("%s: accepted" % name)
                continue
            except grpc.RpcError as err:
                problems = []
                if err.code().name != code:
                    problems.append("code %s (%s), expected %s"
                                    % (err.code().name, err.details()[:200], code))
                trailers = err.trailing_metadata() or ()
                size = len((err.details() or "").encode("utf-8"))
                size += sum(len(k) + len(v) for k, v in trailers)
                largest = max(largest, (size, name))
                if size > METADATA_LIMIT:
                    problems.append("%d bytes of message and trailers" % size)
                details = [v for k, v in trailers if k == "grpc-status-details-bin"]
                if len(details) != 1:
                    problems.append("no grpc-status-details-bin")
                else:
                    try:
                        st = rpc_status_pb2.RpcStatus()
                        st.ParseFromString(details[0])
                        got_field, got_reason = "", ""
                        for any_ in st.details:
                            if any_.type_url.endswith("/google.rpc.ErrorInfo"):
                                info = rpc_status_pb2.ErrorInfo()
                                info.ParseFromString(any_.value)
                                got_reason = info.reason
                            elif any_.type_url.endswith("/google.rpc.BadRequest"):
                                bad = rpc_status_pb2.BadRequest()
                                bad.ParseFromString(any_.value)
                                got_field = bad.field_violations[0].field
                        if not got_reason:
                            problems.append("no ErrorInfo reason")
                        if not got_field.startswith(field):
                            problems.append("field %r, expected %r..." % (got_field, field))
                    except Exception as e:  # DecodeError: a string that is not UTF-8
                        problems.append("details do not decode: %s" % e)
                if problems:
                    failures.append("%s: %s" % (name, "; ".join(problems)))
    for f in failures:
        print("FAIL", f)
    print("python_errors: %d refusals checked, %d failed; the largest reply %d bytes (%s)"
          % (checked, len(failures), largest[0], largest[1]))
    return 1 if failures or checked == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
