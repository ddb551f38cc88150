// Reading the small files of TLS and bearer tokens (server/auth.cc, client/service_client.cc):
// certificates, which are public, and secrets (a token file, a private key). A secret file that
// others can read, or that group or others can write, is refused rather than used with a
// warning: whoever reads it holds the secret, whoever writes it can put their own in, and
// `chmod 600 FILE` fixes it (docs/security.md).
#ifndef ALICEBENCH_WORKER_COMMON_SECRET_FILE_H_
#define ALICEBENCH_WORKER_COMMON_SECRET_FILE_H_

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"

namespace alicebench {

// These files are a few kilobytes (a token file of many tokens, a certificate chain); a larger
// file is surely not the one meant.
inline constexpr off_t kMaxSecretFileBytes = 1 << 20;

// The bytes of a regular file of at most kMaxSecretFileBytes; with `secret`, refused when its
// mode is too open. Errors are InvalidArgument FieldErrors of `field`, where the path came from
// ("server.auth.tokens_file", "--token-file"): "FIELD: PATH: what is wrong".
inline absl::StatusOr<std::string> ReadSmallFile(const std::string& path, const std::string& field,
                                                 bool secret) {
  auto refuse = [&](const std::string& what) {
    return FieldError(absl::StatusCode::kInvalidArgument, field, absl::StrCat(path, ": ", what));
  };
  if (path.empty()) return FieldError(absl::StatusCode::kInvalidArgument, field, "empty path");
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return refuse(absl::StrCat("cannot open: ", std::strerror(errno)));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    return refuse(absl::StrCat("cannot stat: ", std::strerror(err)));
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    return refuse("not a regular file");
  }
  if (secret && (st.st_mode & (S_IROTH | S_IWOTH | S_IWGRP)) != 0) {
    ::close(fd);
    char mode[8];
    std::snprintf(mode, sizeof(mode), "%04o", static_cast<unsigned>(st.st_mode & 07777));
    return refuse(absl::StrCat("mode ", mode,
                               " lets others read it or group or others write it; it holds a "
                               "secret: chmod 600 it"));
  }
  if (st.st_size > kMaxSecretFileBytes) {
    ::close(fd);
    return refuse(absl::StrCat(st.st_size, " bytes; at most ", kMaxSecretFileBytes));
  }
  std::string text(static_cast<size_t>(st.st_size), '\0');
  size_t got = 0;
  while (got < text.size()) {
    const ssize_t n = ::read(fd, text.data() + got, text.size() - got);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const int err = errno;
      ::close(fd);
      return refuse(absl::StrCat("cannot read: ", std::strerror(err)));
    }
    if (n == 0) break;  // the file shrank since fstat
    got += static_cast<size_t>(n);
  }
  ::close(fd);
  text.resize(got);
  return text;
}

inline absl::StatusOr<std::string> ReadSecretFile(const std::string& path,
                                                  const std::string& field) {
  return ReadSmallFile(path, field, /*secret=*/true);
}
inline absl::StatusOr<std::string> ReadPublicFile(const std::string& path,
                                                  const std::string& field) {
  return ReadSmallFile(path, field, /*secret=*/false);
}

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_COMMON_SECRET_FILE_H_
