#include "pipeline/types/atomic_file.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <sstream>

#include "pipeline/types/error.hpp"

namespace binpick {
namespace fs = std::filesystem;

namespace {

std::string host_name() {
  char buf[256] = {};
  if (::gethostname(buf, sizeof buf - 1) != 0 || buf[0] == '\0') return "host";
  std::string h(buf);
  for (char& c : h)
    if (c == '/' || c == '.') c = '-';  // keeps the name one path part, with ".tmp" its only suffix
  return h;
}

// Hidden temp name beside the target, unique to this process on this host:
// dataset shards on several machines (or in containers, where every pid
// may be the same) write the same shared files into one folder. Built
// with append: GCC 12 warns falsely on "." + std::string.
fs::path temp_path(const fs::path& path) {
  std::string tail = ".";
  tail.append(host_name()).append(".").append(std::to_string(::getpid())).append(".tmp");
  // A name near NAME_MAX (255 bytes) is cut short, and a hash of it keeps
  // two such names apart, so that its temporary is still a valid name
  // (else an output would fail only at its end).
  std::string base = path.filename().string();
  const size_t room = 255 - std::min<size_t>(254 - 17, tail.size() + 1);
  if (base.size() > room) {
    char hash[20];
    std::snprintf(hash, sizeof hash, "-%016zx", std::hash<std::string>{}(base));
    base = base.substr(0, room - 17) + hash;
  }
  std::string name = ".";
  name.append(base).append(tail);
  return path.parent_path() / name;
}

// Writes `bytes` to `tmp` (fsync'd if durable); on failure removes it and throws for `path`.
void write_temp(const fs::path& tmp, const fs::path& path, std::string_view bytes, bool durable) {
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f)
    throw make_error(path.string(), std::string("cannot create file: ") + std::strerror(errno),
                     "Check that the folder exists and is writable");
  const size_t n = std::fwrite(bytes.data(), 1, bytes.size(), f);
  const bool ok = n == bytes.size() && std::fflush(f) == 0 && (!durable || ::fsync(::fileno(f)) == 0);
  std::fclose(f);
  if (!ok) {
    std::remove(tmp.c_str());
    throw make_error(path.string(), "write failed (disk full?)", "Free space and rerun");
  }
}

// Makes `dir` and a probe file in it, then removes what it made.
void check_output_folder_writable(const fs::path& dir) {
  std::error_code ec;
  const auto created = create_directories_tracked(dir);
  try {
    write_file_atomic(dir / ".binpick_write_check", std::string_view(), false);
  } catch (...) {
    remove_created_directories(created);
    throw;
  }
  fs::remove(dir / ".binpick_write_check", ec);
  remove_created_directories(created);
}

}  // namespace

void write_file_atomic(const fs::path& path, std::string_view bytes, bool durable) {
  const fs::path tmp = temp_path(path);
  write_temp(tmp, path, bytes, durable);
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    throw make_error(path.string(), "cannot move temporary file into place: " + ec.message(), "");
  }
}

bool write_file_exclusive(const fs::path& path, std::string_view bytes) {
  const fs::path tmp = temp_path(path);
  write_temp(tmp, path, bytes, true);
  if (::link(tmp.c_str(), path.c_str()) == 0) {
    std::remove(tmp.c_str());
    return true;
  }
  const int err = errno;
  if (err == EEXIST) {
    std::remove(tmp.c_str());
    return false;
  }
  std::error_code ec;
  if (err == EPERM || err == ENOTSUP || err == EOPNOTSUPP || err == ENOSYS) {  // no hard links here
    if (fs::exists(path, ec)) {
      std::remove(tmp.c_str());
      return false;
    }
    fs::rename(tmp, path, ec);
    if (!ec) return true;
  }
  std::remove(tmp.c_str());
  throw make_error(path.string(), std::string("cannot put the file in place: ") + (ec ? ec.message() : std::strerror(err)),
                   "Check that the folder is writable");
}

bool is_atomic_temp_name(const std::string& n) {
  return n.size() > 5 && n[0] == '.' && n.compare(n.size() - 4, 4, ".tmp") == 0;
}

void write_file_atomic(const fs::path& path, const std::vector<unsigned char>& bytes, bool durable) {
  write_file_atomic(path, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()), durable);
}

void sync_filesystem(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;
  ::syncfs(fd);
  ::close(fd);
}

std::vector<fs::path> create_directories_tracked(const fs::path& dir) {
  std::vector<fs::path> missing;
  for (fs::path p = fs::absolute(dir).lexically_normal(); !p.empty() && !fs::exists(p);
       p = p.parent_path()) {
    missing.push_back(p);
    if (p == p.parent_path()) break;
  }
  std::vector<fs::path> created;
  for (auto it = missing.rbegin(); it != missing.rend(); ++it) {
    std::error_code ec;
    if (!fs::create_directory(*it, ec) && ec) {
      remove_created_directories(created);
      throw make_error(it->string(), "cannot create folder: " + ec.message(),
                       "Choose an output folder you can write to");
    }
    created.push_back(*it);
  }
  if (!fs::is_directory(dir))
    throw make_error(dir.string(), "output path exists and is not a folder", "Choose another --out");
  return created;
}

void remove_created_directories(const std::vector<fs::path>& created) {
  for (auto it = created.rbegin(); it != created.rend(); ++it) {
    std::error_code ec;
    fs::remove(*it, ec);  // only removes empty folders
  }
}

void check_new_output_folder(const fs::path& dir) {
  std::error_code ec;
  if (fs::exists(dir, ec)) {
    if (!fs::is_directory(dir, ec))
      throw make_error(dir.string(), "output path exists and is not a folder", "Choose a new or empty --out");
    if (!fs::is_empty(dir, ec))
      throw make_error(dir.string(), "output folder exists and is not empty", "Choose a new or empty --out");
  }
  check_output_folder_writable(dir);
}

void check_output_folder_for(const fs::path& dir, const std::vector<std::string>& own) {
  std::error_code ec;
  if (fs::is_directory(dir, ec))
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string n = e.path().filename().string();
      if (std::find(own.begin(), own.end(), n) != own.end() || is_atomic_temp_name(n)) continue;
      std::string list;
      for (const std::string& o : own) list += (list.empty() ? "" : ", ") + o;
      throw make_error(dir.string(), "output folder holds other files than this command's own (" + list + "), e.g. " + n,
                       "Choose a new or empty --out, or one this command wrote");
    }
  check_output_folder_writable(dir);
}


void write_new_folder(const fs::path& dir_in, const std::vector<FolderFile>& files,
                      const std::vector<std::string>& folders) {
  // Links resolved: an --out that links to an empty folder fills that folder.
  std::error_code ec;
  fs::path dir = fs::weakly_canonical(fs::absolute(dir_in), ec);
  if (ec) dir = fs::absolute(dir_in).lexically_normal();
  if (dir.filename().empty()) dir = dir.parent_path();  // "out/" names "out"
  const auto created = create_directories_tracked(dir.parent_path());
  const fs::path staging = temp_path(dir);
  fs::remove_all(staging, ec);  // this host and pid's: left by a killed process
  try {
    fs::create_directory(staging);
    for (const std::string& f : folders) fs::create_directories(staging / f);
    for (const FolderFile& f : files) {
      fs::create_directories((staging / f.name).parent_path());
      write_file_atomic(staging / f.name, f.bytes, false);
    }
  } catch (const fs::filesystem_error& e) {
    fs::remove_all(staging, ec);
    remove_created_directories(created);
    throw make_error(dir_in.string(), std::string("cannot write the output: ") + e.code().message(),
                     "Check that the folder is writable and has free space");
  } catch (...) {
    fs::remove_all(staging, ec);
    remove_created_directories(created);
    throw;
  }
  sync_filesystem(staging);  // the files reach the disk before the folder appears
  if (::rename(staging.c_str(), dir.c_str()) == 0) return;  // replaces `dir` only if it is an empty folder
  const int err = errno;
  if (err == ENOTEMPTY || err == EEXIST || err == ENOTDIR)
    throw make_error(dir_in.string(), "is no longer a new or empty folder: something else wrote it while this run ran",
                     "This run's output is in " + staging.string() + ": rename it to keep it");
  // Elsewhere (`dir` a mount point or another process's working folder):
  // the files one by one, as atomic writes.
  try {
    for (const std::string& f : folders) fs::create_directories(dir / f);
    for (const FolderFile& f : files) {
      fs::create_directories((dir / f.name).parent_path());
      write_file_atomic(dir / f.name, f.bytes);
    }
  } catch (...) {
    for (const FolderFile& f : files) fs::remove(dir / f.name, ec);
    fs::remove_all(staging, ec);
    throw;
  }
  fs::remove_all(staging, ec);
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::error_code ec;
  if (!in) throw make_error(path.string(), "cannot open file", "Check the path");
  if (fs::is_directory(path, ec)) throw make_error(path.string(), "is a folder, not a file", "Check the path");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

FileLock::~FileLock() {
  if (fd_ >= 0) ::close(fd_);  // closing the last descriptor releases the lock
}

bool FileLock::try_lock(const fs::path& path, Mode mode) {
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
  // Read-write, so that the lock also holds across machines on NFS, which
  // emulates flock with POSIX locks (an exclusive one needs a writable file).
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0)
    throw make_error(path.string(), std::string("cannot make the lock file: ") + std::strerror(errno),
                     "Check that the folder is writable");
  const int how = (mode == Mode::exclusive ? LOCK_EX : LOCK_SH) | LOCK_NB;
  int rc;
  do rc = ::flock(fd, how);
  while (rc != 0 && errno == EINTR);
  if (rc == 0) {
    fd_ = fd;
    return true;
  }
  const int err = errno;
  ::close(fd);
  return err != EWOULDBLOCK;  // EINVAL, ENOLCK, ENOSYS...: no locks on this filesystem
}

}  // namespace binpick
