"""A seamap client in another language: generates Python stubs from proto/ with
grpcio-tools, lists the sessions and asks for occupancy at points.

Usage: grpc_client.py HOST:PORT SESSION x,y,z [x,y,z ...]
With SEAMAP_TOKEN set, every call carries `authorization: Bearer $SEAMAP_TOKEN`; with
SEAMAP_CA set (a PEM file), it connects over TLS trusting those authorities, presenting
the client certificate SEAMAP_CLIENT_CERT with its key SEAMAP_CLIENT_KEY when both are set.
Prints JSON: {"sessions": [...], "map_version": V, "probability": [...], "state": [...]},
or {"code": "UNAUTHENTICATED", "details": "..."} when the server refuses a call.
"""
import os
import json
import pathlib
import sys
import tempfile

import grpc
from grpc_tools import protoc

PROTO_ROOT = pathlib.Path(__file__).resolve().parents[2] / "proto"


def generate_stubs(out_dir):
    files = sorted(str(p.relative_to(PROTO_ROOT)) for p in (PROTO_ROOT / "seamap" / "v1").glob("*.proto"))
    args = ["grpc_tools.protoc", f"-I{PROTO_ROOT}", f"--python_out={out_dir}", f"--grpc_python_out={out_dir}"]
    if protoc.main(args + files) != 0:
        sys.exit("protoc failed on " + ", ".join(files))
    sys.path.insert(0, out_dir)


def main():
    address, session, *points = sys.argv[1:]
    with tempfile.TemporaryDirectory() as out_dir:
        generate_stubs(out_dir)
        from seamap.v1 import map_pb2, map_pb2_grpc, session_pb2, session_pb2_grpc

        token = os.environ.get("SEAMAP_TOKEN")
        metadata = [("authorization", f"Bearer {token}")] if token else None
        ca = os.environ.get("SEAMAP_CA")
        if ca:
            cert, key = os.environ.get("SEAMAP_CLIENT_CERT"), os.environ.get("SEAMAP_CLIENT_KEY")
            credentials = grpc.ssl_channel_credentials(
                root_certificates=pathlib.Path(ca).read_bytes(),
                private_key=pathlib.Path(key).read_bytes() if cert and key else None,
                certificate_chain=pathlib.Path(cert).read_bytes() if cert and key else None)
            channel = grpc.secure_channel(address, credentials)
        else:
            channel = grpc.insecure_channel(address)
        with channel:
            try:
                listed = session_pb2_grpc.SessionsStub(channel).ListSessions(
                    session_pb2.ListSessionsRequest(), metadata=metadata)
                xyz = [float(v) for p in points for v in p.split(",")]
                answer = map_pb2_grpc.MapStub(channel).OccupancyAt(
                    map_pb2.OccupancyRequest(session_id=session, xyz_m=xyz), metadata=metadata)
            except grpc.RpcError as e:
                print(json.dumps({"code": e.code().name, "details": e.details()}))
                return
            states = [map_pb2.VoxelState.Name(s) for s in answer.voxels.state]
            print(json.dumps({
                "sessions": [s.session_id for s in listed.sessions],
                "map_version": answer.map_version,
                "probability": list(answer.voxels.probability),
                "state": states,
            }))


if __name__ == "__main__":
    main()
