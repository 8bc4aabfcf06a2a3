"""A replica of a session's map kept from seamap's HTTP push channel (Server-Sent Events,
`GET /v1/sessions/{id}/watch`), with nothing but Python's standard library: resets clear
it, deltas overwrite voxels.

Usage: watch_map.py HOST:PORT SESSION [--stall SECONDS] [--idle SECONDS] [--token TOKEN]
Prints `ready` once the stream is open; with --stall it then reads nothing for that long,
through a 4 KB receive buffer, so the server soon finds it behind. It stops once no
event came for --idle seconds (default 3) after the first, and prints JSON:
{"map_version": V, "events": N, "first_is_reset": bool, "resets_after_first": R,
 "voxels": [[x, y, z, probability, state], ...]}.
"""
import http.client
import json
import socket
import sys
import threading
import time


class SmallReceiveBuffer(http.client.HTTPConnection):
    """A connection whose socket takes little before the sender has to wait."""

    def connect(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self.sock.connect((self.host, self.port))


def events(response):
    """Each event's `data` as a string, per the SSE format (comments skipped)."""
    data = []
    while True:
        line = response.readline()
        if not line:
            return
        line = line.decode().rstrip("\r\n")
        if line == "":
            if data:
                yield "\n".join(data)
            data = []
        elif line.startswith("data:"):
            value = line[5:]
            data.append(value[1:] if value.startswith(" ") else value)


def main():
    args = sys.argv[1:]
    options = {"--stall": "0", "--idle": "3", "--token": None}
    for name in list(options):
        if name in args:
            at = args.index(name)
            options[name] = args[at + 1]
            del args[at:at + 2]
    address, session = args
    host, port = address.rsplit(":", 1)
    stall = float(options["--stall"])
    connection = (SmallReceiveBuffer if stall > 0 else http.client.HTTPConnection)(host, int(port))
    headers = {"Accept": "text/event-stream"}
    if options["--token"]:
        headers["Authorization"] = "Bearer " + options["--token"]
    connection.request("GET", f"/v1/sessions/{session}/watch?from_version=0", headers=headers)
    response = connection.getresponse()
    if response.status != 200:
        sys.exit(f"watch: HTTP {response.status}: {response.read().decode()}")
    print("ready", flush=True)
    time.sleep(stall)

    replica, version, count, resets, first_is_reset = {}, 0, 0, 0, False
    last_event = [None]

    def idle_stop():
        while True:
            time.sleep(0.1)
            if last_event[0] is not None and time.time() - last_event[0] > float(options["--idle"]):
                connection.sock.shutdown(socket.SHUT_RDWR)
                return

    threading.Thread(target=idle_stop, daemon=True).start()
    try:
        for data in events(response):
            delta = json.loads(data)
            last_event[0] = time.time()
            count += 1
            if delta["reset"]:
                if count == 1:
                    first_is_reset = True
                else:
                    resets += 1
                replica.clear()
            columns = delta["voxels"]
            xyz = columns["xyz_m"]
            for i, (p, state) in enumerate(zip(columns["probability"], columns["state"])):
                replica[(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2])] = (p, state)
            if delta["map_version"] < version and not delta["reset"]:
                sys.exit(f"delta {delta['map_version']} after {version}: out of order")
            version = delta["map_version"]
    except (OSError, http.client.IncompleteRead):
        pass  # the idle stop shut the socket
    voxels = sorted([x, y, z, p, s] for (x, y, z), (p, s) in replica.items())
    print(json.dumps({"map_version": version, "events": count, "first_is_reset": first_is_reset,
                      "resets_after_first": resets, "voxels": voxels}))


if __name__ == "__main__":
    main()
