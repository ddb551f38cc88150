// Whether a host:port stays on this machine: the server's listen address (CheckListenPolicy in
// server/auth.h) and the address a client dials with a token but without TLS (MakeChannel in
// client/service_client.h).
#ifndef ALICEBENCH_WORKER_COMMON_LOOPBACK_H_
#define ALICEBENCH_WORKER_COMMON_LOOPBACK_H_

#include <string>

#include "absl/strings/match.h"

namespace alicebench {

// Whether `address` is loopback only: 127.0.0.0/8, ::1, localhost, or a unix socket. ":PORT",
// "0.0.0.0:PORT" and "[::]:PORT" are every interface, so not.
inline bool IsLoopbackListen(const std::string& address) {
  const size_t colon = address.rfind(':');
  std::string host = colon == std::string::npos ? address : address.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  return host == "localhost" || host == "::1" || absl::StartsWith(host, "127.") ||
         absl::StartsWith(address, "unix:");
}

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_COMMON_LOOPBACK_H_
