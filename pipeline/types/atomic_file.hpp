#pragma once
// Atomic output: write to a temporary file beside the target, then rename.
// A reader never sees a half-written file and a crash leaves no partial output.
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace binpick {

// `durable`: fsync the file before the rename, so it also survives a power
// loss. Bulk writers pass false and call sync_filesystem() once per batch.
void write_file_atomic(const std::filesystem::path& path, std::string_view bytes, bool durable = true);
void write_file_atomic(const std::filesystem::path& path, const std::vector<unsigned char>& bytes,
                       bool durable = true);

// write_file_atomic that never replaces a file: the bytes go in place only
// if `path` does not exist (a hard link of the durable temporary file, so
// two processes racing for one path cannot both win). Returns false, and
// writes nothing, if `path` exists. On a filesystem without hard links it
// falls back to a rename after an existence check, which a race can beat.
bool write_file_exclusive(const std::filesystem::path& path, std::string_view bytes);

// Whether a file name is one of write_file_atomic's temporaries
// (".NAME.HOST.PID.tmp"): a write in flight, or one a kill cut short.
bool is_atomic_temp_name(const std::string& file_name);

// Flushes everything written to the filesystem that holds `path` (syncfs).
void sync_filesystem(const std::filesystem::path& path);

// Creates `dir` (and parents) and returns the folders it had to create, so that
// a failing command can remove exactly what it made.
std::vector<std::filesystem::path> create_directories_tracked(const std::filesystem::path& dir);

// Removes the folders created by create_directories_tracked (deepest first),
// only if they are empty. Used on failure to leave nothing behind.
void remove_created_directories(const std::vector<std::filesystem::path>& created);

// For a command that writes its output at the end: fails now, with the
// path and the reason, if `dir` exists and is not an empty folder, or if it
// cannot be made or written (under a file, a read-only filesystem). It
// makes `dir` and a probe file in it, then removes what it made, so a long
// run cannot fail only at its end, and a failed check leaves nothing.
void check_new_output_folder(const std::filesystem::path& dir);
// The same for a command that writes a few fixed files and may write again
// into a folder it wrote before: `dir` may also hold those files (`own`)
// and temporary files of killed writes, but nothing else, so a mistyped
// --out (a home folder, "/") gets no files mixed into it.
void check_output_folder_for(const std::filesystem::path& dir, const std::vector<std::string>& own);

// One file of a folder written at once: a path relative to the folder and its bytes.
struct FolderFile {
  std::string name;  // e.g. "report.md", "overlays/tp_000.png"
  std::string_view bytes;
};
inline std::string_view bytes_of(const std::vector<unsigned char>& v) {
  return {reinterpret_cast<const char*>(v.data()), v.size()};
}

// For a command that writes its output at its end, into a folder that
// check_new_output_folder found new or empty: the files (and the empty
// subfolders `folders`) go into a hidden folder beside `dir`
// (".NAME.HOST.PID.tmp"), which is then renamed into place. So `dir` holds
// all of the output or none of it, even if the run is killed while it
// writes, and two runs into one `dir` cannot mix their files: if another
// run filled `dir` meanwhile, the error names the hidden folder, which keeps
// this run's output.
void write_new_folder(const std::filesystem::path& dir, const std::vector<FolderFile>& files,
                      const std::vector<std::string>& folders = {});

std::string read_file(const std::filesystem::path& path);

// An advisory lock on a file (flock; the file is made if missing), held
// until the object goes or the process ends, so a killed run leaves none.
// Runs that may share a folder take it shared; a run that removes what
// others may be writing takes it exclusively.
class FileLock {
 public:
  enum class Mode { shared, exclusive };
  FileLock() = default;
  ~FileLock();
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;
  // False, holding nothing, if another process (or another FileLock here)
  // holds a lock that conflicts. Never waits. True, holding nothing, where
  // the filesystem has no locks (some cluster filesystems without their
  // lock option): there nothing is kept apart, as before this lock. Throws
  // if the file cannot be made.
  bool try_lock(const std::filesystem::path& path, Mode mode);

 private:
  int fd_ = -1;
};

}  // namespace binpick
