// User input inside error messages. A message may quote what the user wrote, but it travels in
// gRPC trailers (8 KiB by default for all metadata) and in proto3 `string` fields (which must
// be valid UTF-8, or a client cannot decode them). So every quote of input is escaped and
// bounded here, and every outgoing message passes SanitizeText once more (server/errors.cc).
#ifndef ALICEBENCH_WORKER_MODEL_QUOTE_H_
#define ALICEBENCH_WORKER_MODEL_QUOTE_H_

#include <cstddef>
#include <string>
#include <string_view>

namespace alicebench {

// How much of one piece of input a message quotes: enough to recognise a value or a line,
// small enough that a message with a few quotes stays far below the 8 KiB metadata limit.
inline constexpr size_t kMaxQuotedChars = 100;

// `s` as valid, printable UTF-8: valid multi-byte characters are kept; invalid bytes and
// control characters become \xNN (\n, \t, \r as such); at most `max_chars` characters of `s`
// are kept, then "..." and how many bytes were left out. Backslashes and double quotes are
// escaped when `escape_quotes`.
std::string EscapeText(std::string_view s, size_t max_chars, bool escape_quotes);

// "\"" + EscapeText(s, kMaxQuotedChars, true) + "\"": the one way input is quoted in messages.
std::string QuoteInput(std::string_view s);

// A file name the user gave on their own machine (the client's messages about their spec and
// CSV files; a server opens no file a request names): escaped, and kept whole up to PATH_MAX,
// since the end of a path is the part that tells files apart.
inline constexpr size_t kMaxQuotedPathChars = 4096;
std::string QuotePath(std::string_view path);

// A whole message made safe to send: valid UTF-8 and at most `max_bytes` bytes (plus the
// note of what was cut). Text that is already valid and short is returned unchanged.
std::string SanitizeText(std::string_view s, size_t max_bytes);

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_MODEL_QUOTE_H_
