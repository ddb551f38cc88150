#include "client/algorithm_select.h"

#include <cstddef>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace alicebench {
namespace {

// The error lists the job's labels up to this many characters: a job has up to 64 algorithms
// of up to 128 characters each.
constexpr size_t kMaxListedLabelChars = 400;

}  // namespace

bool GlobMatch(std::string_view pattern, std::string_view text) {
  // Iterative, with backtracking to the last `*` only: O(|pattern| x |text|) at worst.
  size_t p = 0, t = 0;
  size_t star = std::string_view::npos, mark = 0;
  while (t < text.size()) {
    if (p < pattern.size() && (pattern[p] == '?' || pattern[p] == text[t])) {
      ++p;
      ++t;
    } else if (p < pattern.size() && pattern[p] == '*') {
      star = p++;
      mark = t;
    } else if (star != std::string_view::npos) {
      p = star + 1;
      t = ++mark;
    } else {
      return false;
    }
  }
  while (p < pattern.size() && pattern[p] == '*') ++p;
  return p == pattern.size();
}

std::vector<std::string> SplitAlgorithmList(std::string_view list) {
  std::vector<std::string> out;
  std::string item;
  int depth = 0;
  auto flush = [&] {
    const size_t b = item.find_first_not_of(" \t");
    if (b != std::string::npos) out.push_back(item.substr(b, item.find_last_not_of(" \t") - b + 1));
    item.clear();
  };
  for (const char c : list) {
    if (c == '[') ++depth;
    if (c == ']' && depth > 0) --depth;
    if (c == ',' && depth == 0) {
      flush();
      continue;
    }
    item += c;
  }
  flush();
  return out;
}

absl::StatusOr<std::vector<std::string>> SelectAlgorithms(const v1::ReportInfo& info,
                                                          std::string_view list) {
  const std::vector<std::string> items = SplitAlgorithmList(list);
  std::vector<bool> chosen(info.algorithms_size(), false);
  for (const std::string& item : items) {
    bool any = false;
    for (int a = 0; a < info.algorithms_size(); ++a) {
      if (GlobMatch(item, info.algorithms(a).label())) chosen[a] = any = true;
    }
    if (!any) {
      std::string labels;
      for (int a = 0; a < info.algorithms_size(); ++a) {
        const std::string& l = info.algorithms(a).label();
        if (labels.size() + l.size() > kMaxListedLabelChars) {
          absl::StrAppend(&labels, ", ... (", info.algorithms_size() - a, " more)");
          break;
        }
        absl::StrAppend(&labels, a == 0 ? "" : ", ", l);
      }
      return absl::InvalidArgumentError(
          absl::StrCat("--algorithms: \"", item, "\" matches no algorithm of the job; its ",
                       "algorithms: ", labels, " (patterns: * and ? only, [ and ] are literal)"));
    }
  }
  std::vector<std::string> out;
  for (int a = 0; a < info.algorithms_size(); ++a) {
    if (chosen[a]) out.push_back(info.algorithms(a).label());
  }
  return out;
}

}  // namespace alicebench
