#pragma once
// NumPy .npz archives: a zip reader for STORED (uncompressed) entries, and a stored-zip writer.
//
// What np.savez writes (and what AMASS ships) is a plain zip: one "NAME.npy" entry per array, no
// compression. The reader finds the end-of-central-directory record (and the zip64 records when
// present), reads the central directory once, and reads an entry's bytes only when asked, so a
// large archive costs memory for one array at a time. Each entry's CRC-32 is verified.
//
// Rejected with a message naming the file and the entry: not a zip (no end record), truncated or
// inconsistent directory / local headers, entries past the end of the file, multi-disk archives,
// encrypted entries, CRC mismatch, duplicate names, and compressed entries: deflate (what
// np.savez_compressed writes) gets a message saying how to convert the file.
//
//   NpzFile f("seq.npz");               // reads the directory only
//   if (f.contains("poses")) { NpyArray p = f.read("poses"); }
#include <algorithm>
#include <array>
#include <cstdint>
#include <fstream>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "../core/error.hpp"
#include "npy.hpp"

namespace sparsepose::io {

namespace detail {

inline uint32_t crc32_update(uint32_t crc, const unsigned char* p, size_t n) {
    static const std::array<uint32_t, 256> table = [] {
        std::array<uint32_t, 256> t{};
        for (uint32_t i = 0; i < 256; ++i) {
            uint32_t c = i;
            for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
            t[i] = c;
        }
        return t;
    }();
    crc = ~crc;
    for (size_t i = 0; i < n; ++i) crc = table[(crc ^ p[i]) & 0xFFu] ^ (crc >> 8);
    return ~crc;
}
inline uint32_t crc32(const unsigned char* p, size_t n) { return crc32_update(0, p, n); }

}  // namespace detail

class NpzFile {
public:
    struct Entry {
        std::string name;           // entry name in the zip, e.g. "poses.npy"
        uint16_t method = 0;        // 0 stored, 8 deflate
        uint16_t flags = 0;
        uint32_t crc = 0;
        uint64_t compressed_size = 0;
        uint64_t size = 0;
        uint64_t local_header_offset = 0;
    };

    explicit NpzFile(std::string path) : path_(std::move(path)) { read_directory(); }

    const std::string& path() const { return path_; }
    const std::vector<Entry>& entries() const { return entries_; }
    // Array names: entry names with ".npy" removed, in archive order.
    std::vector<std::string> names() const {
        std::vector<std::string> out;
        for (const auto& e : entries_) out.push_back(array_name(e.name));
        return out;
    }
    bool contains(const std::string& name) const { return find(name) != nullptr; }

    // Reads and parses one array ("poses" or "poses.npy").
    NpyArray read(const std::string& name) const {
        const Entry* e = find(name);
        if (!e) {
            std::string have;
            for (const auto& x : entries_) have += (have.empty() ? "" : ", ") + array_name(x.name);
            fail("npz ", path_, ": no array '", name, "' (the archive has: ", have.empty() ? "nothing" : have, ")");
        }
        const auto bytes = read_entry(*e);
        return parse_npy(bytes.data(), bytes.size(), path_ + ":" + e->name);
    }

    // dtype and shape of one array (bytes left empty), reading only the entry's .npy header.
    NpyArray read_header(const std::string& name) const {
        const Entry* e = find(name);
        if (!e) fail("npz ", path_, ": no array '", name, "'");
        const uint64_t data_offset = check_entry(*e);
        std::ifstream in(path_, std::ios::binary);
        if (!in) fail("npz ", path_, ": cannot open");
        std::vector<unsigned char> head(static_cast<size_t>(std::min<uint64_t>(e->size, 1u << 16)));
        read_at(in, data_offset, head.data(), head.size(), "npz " + path_ + ": entry '" + e->name + "'");
        size_t offset = 0;
        const std::string what = path_ + ":" + e->name;
        NpyArray a = parse_npy_header(head.data(), head.size(), what, &offset);
        if (npy_data_bytes(a, what) != e->size - offset)
            fail("npy ", what, ": data size mismatch: shape ", a.shape_str(), " of dtype '", a.dtype, "' needs ",
                 npy_data_bytes(a, what), " bytes, the entry has ", e->size - offset);
        return a;
    }

    // The raw bytes of one entry (CRC-checked).
    std::vector<unsigned char> read_entry(const Entry& e) const {
        const uint64_t data_offset = check_entry(e);
        std::ifstream in(path_, std::ios::binary);
        if (!in) fail("npz ", path_, ": cannot open");
        std::vector<unsigned char> buf(static_cast<size_t>(e.size));
        read_at(in, data_offset, buf.data(), buf.size(), "npz " + path_ + ": entry '" + e.name + "' data");
        const uint32_t crc = detail::crc32(buf.data(), buf.size());
        if (crc != e.crc)
            fail("npz ", path_, ": entry '", e.name, "': CRC-32 mismatch (stored ", e.crc, ", computed ", crc,
                 "); the file is corrupt");
        return buf;
    }

private:
    // Validates an entry's method, flags and local header; returns the offset of its data.
    uint64_t check_entry(const Entry& e) const {
        const std::string what = "npz " + path_ + ": entry '" + e.name + "'";
        if (e.flags & 0x1u) fail(what, " is encrypted");
        if (e.method == 8 || e.method == 9)
            fail(what, " is deflate-compressed (np.savez_compressed); this reader reads stored entries only. ",
                 "Convert the file with numpy: d = dict(np.load('IN.npz')); np.savez('OUT.npz', **d)");
        if (e.method != 0) fail(what, " uses compression method ", e.method, "; only stored (0) entries are supported");
        if (e.compressed_size != e.size)
            fail(what, " is stored but its compressed size ", e.compressed_size, " differs from its size ", e.size);
        std::ifstream in(path_, std::ios::binary);
        if (!in) fail("npz ", path_, ": cannot open");
        // Local header: 30 fixed bytes, then name and extra field, then the data.
        if (e.local_header_offset > file_size_ || file_size_ - e.local_header_offset < 30)
            fail(what, ": local header at offset ", e.local_header_offset, " lies past the end of the file (",
                 file_size_, " bytes)");
        unsigned char lh[30];
        read_at(in, e.local_header_offset, lh, 30, what + " local header");
        if (detail::npy_load_le(lh, 4) != 0x04034b50u)
            fail(what, ": bad local header signature at offset ", e.local_header_offset);
        const uint64_t name_len = detail::npy_load_le(lh + 26, 2), extra_len = detail::npy_load_le(lh + 28, 2);
        const uint64_t local_method = detail::npy_load_le(lh + 8, 2);
        if (local_method != e.method)
            fail(what, ": local header says compression method ", local_method, ", the central directory ", e.method);
        const uint64_t data_offset = e.local_header_offset + 30 + name_len + extra_len;
        if (data_offset > cd_offset_ || e.size > cd_offset_ - data_offset)
            fail(what, ": data (", e.size, " bytes at offset ", data_offset,
                 ") runs into the central directory at offset ", cd_offset_, "; the file is truncated or corrupt");
        return data_offset;
    }

    static std::string array_name(const std::string& entry) {
        if (entry.size() > 4 && entry.compare(entry.size() - 4, 4, ".npy") == 0) return entry.substr(0, entry.size() - 4);
        return entry;
    }
    const Entry* find(const std::string& name) const {
        for (const auto& e : entries_)
            if (e.name == name || array_name(e.name) == name) return &e;
        return nullptr;
    }
    void read_at(std::ifstream& in, uint64_t offset, unsigned char* dst, size_t n, const std::string& what) const {
        in.clear();
        in.seekg(static_cast<std::streamoff>(offset));
        if (!in || !in.read(reinterpret_cast<char*>(dst), static_cast<std::streamsize>(n)))
            fail(what, ": cannot read ", n, " bytes at offset ", offset, " (file is ", file_size_, " bytes)");
    }

    void read_directory() {
        std::ifstream in(path_, std::ios::binary);
        if (!in) fail("cannot open '", path_, "'");
        in.seekg(0, std::ios::end);
        const std::streamoff end = in.tellg();
        if (end < 0) fail("npz ", path_, ": cannot read");
        file_size_ = static_cast<uint64_t>(end);
        const std::string what = "npz " + path_;
        if (file_size_ < 22) fail(what, ": not a zip archive (", file_size_, " bytes, too short for an end record)");
        // The end-of-central-directory record is 22 bytes plus a comment of up to 65535 bytes.
        const uint64_t tail_len = std::min<uint64_t>(file_size_, 22 + 65535);
        std::vector<unsigned char> tail(static_cast<size_t>(tail_len));
        read_at(in, file_size_ - tail_len, tail.data(), tail.size(), what);
        int64_t eocd = -1;
        for (int64_t i = static_cast<int64_t>(tail_len) - 22; i >= 0; --i) {
            const unsigned char* p = tail.data() + i;
            if (detail::npy_load_le(p, 4) == 0x06054b50u &&
                static_cast<uint64_t>(i) + 22 + detail::npy_load_le(p + 20, 2) == tail_len) {
                eocd = i;
                break;
            }
        }
        if (eocd < 0) {
            const unsigned char* h = tail.data();
            if (file_size_ >= 6 && tail_len == file_size_ && h[0] == 0x93 && h[1] == 'N')
                fail(what, ": this is a .npy file, not an .npz archive (read it with read_npy)");
            fail(what, ": not a zip archive (no end-of-central-directory record); truncated or not an .npz");
        }
        const uint64_t eocd_pos = file_size_ - tail_len + static_cast<uint64_t>(eocd);
        const unsigned char* r = tail.data() + eocd;
        uint64_t disk = detail::npy_load_le(r + 4, 2), cd_disk = detail::npy_load_le(r + 6, 2);
        uint64_t n_disk = detail::npy_load_le(r + 8, 2), n_total = detail::npy_load_le(r + 10, 2);
        uint64_t cd_size = detail::npy_load_le(r + 12, 4), cd_offset = detail::npy_load_le(r + 16, 4);
        uint64_t cd_end_limit = eocd_pos;  // the directory must end before this
        // Zip64: a locator right before the end record points at the zip64 end record.
        if (eocd_pos >= 20) {
            unsigned char loc[20];
            read_at(in, eocd_pos - 20, loc, 20, what);
            if (detail::npy_load_le(loc, 4) == 0x07064b50u) {
                const uint64_t z64_pos = detail::npy_load_le(loc + 8, 8);
                if (z64_pos > eocd_pos - 20 || eocd_pos - 20 - z64_pos < 56)
                    fail(what, ": zip64 end record offset ", z64_pos, " is out of range");
                unsigned char z[56];
                read_at(in, z64_pos, z, 56, what);
                if (detail::npy_load_le(z, 4) != 0x06064b50u) fail(what, ": bad zip64 end record signature");
                disk = detail::npy_load_le(z + 16, 4);
                cd_disk = detail::npy_load_le(z + 20, 4);
                n_disk = detail::npy_load_le(z + 24, 8);
                n_total = detail::npy_load_le(z + 32, 8);
                cd_size = detail::npy_load_le(z + 40, 8);
                cd_offset = detail::npy_load_le(z + 48, 8);
                cd_end_limit = z64_pos;
            }
        }
        if (disk != 0 || cd_disk != 0 || n_disk != n_total)
            fail(what, ": multi-disk (split) zip archives are not supported");
        if (cd_offset > cd_end_limit || cd_size > cd_end_limit - cd_offset)
            fail(what, ": central directory (", cd_size, " bytes at offset ", cd_offset,
                 ") does not fit before the end record at ", cd_end_limit, "; the file is truncated or corrupt");
        if (n_total > cd_size / 46)
            fail(what, ": end record claims ", n_total, " entries, more than a ", cd_size,
                 "-byte central directory can hold");
        cd_offset_ = cd_offset;
        std::vector<unsigned char> cd(static_cast<size_t>(cd_size));
        read_at(in, cd_offset, cd.data(), cd.size(), what);
        size_t pos = 0;
        for (uint64_t k = 0; k < n_total; ++k) {
            if (cd.size() - pos < 46) fail(what, ": central directory entry ", k, " is truncated");
            const unsigned char* c = cd.data() + pos;
            if (detail::npy_load_le(c, 4) != 0x02014b50u)
                fail(what, ": bad central directory signature at entry ", k);
            Entry e;
            e.flags = static_cast<uint16_t>(detail::npy_load_le(c + 8, 2));
            e.method = static_cast<uint16_t>(detail::npy_load_le(c + 10, 2));
            e.crc = static_cast<uint32_t>(detail::npy_load_le(c + 16, 4));
            e.compressed_size = detail::npy_load_le(c + 20, 4);
            e.size = detail::npy_load_le(c + 24, 4);
            const size_t name_len = static_cast<size_t>(detail::npy_load_le(c + 28, 2));
            const size_t extra_len = static_cast<size_t>(detail::npy_load_le(c + 30, 2));
            const size_t comment_len = static_cast<size_t>(detail::npy_load_le(c + 32, 2));
            const uint64_t entry_disk = detail::npy_load_le(c + 34, 2);
            e.local_header_offset = detail::npy_load_le(c + 42, 4);
            if (cd.size() - pos - 46 < name_len + extra_len + comment_len)
                fail(what, ": central directory entry ", k, " is truncated");
            e.name.assign(reinterpret_cast<const char*>(c + 46), name_len);
            // Zip64 extended information (id 1): the 0xFFFFFFFF fields, in this order.
            const unsigned char* x = c + 46 + name_len;
            size_t xp = 0;
            while (xp + 4 <= extra_len) {
                const uint64_t id = detail::npy_load_le(x + xp, 2), len = detail::npy_load_le(x + xp + 2, 2);
                if (xp + 4 + len > extra_len) fail(what, ": entry '", e.name, "' has a malformed extra field");
                if (id == 1) {
                    const unsigned char* f = x + xp + 4;
                    uint64_t fp = 0;
                    auto take = [&](uint64_t& field) {
                        if (fp + 8 > len) fail(what, ": entry '", e.name, "' has a short zip64 extra field");
                        field = detail::npy_load_le(f + fp, 8);
                        fp += 8;
                    };
                    if (e.size == 0xFFFFFFFFu) take(e.size);
                    if (e.compressed_size == 0xFFFFFFFFu) take(e.compressed_size);
                    if (e.local_header_offset == 0xFFFFFFFFu) take(e.local_header_offset);
                }
                xp += 4 + static_cast<size_t>(len);
            }
            if (entry_disk != 0 && entry_disk != 0xFFFFu)
                fail(what, ": multi-disk (split) zip archives are not supported");
            if (e.local_header_offset >= cd_offset)
                fail(what, ": entry '", e.name, "' starts at offset ", e.local_header_offset,
                     ", inside or after the central directory at ", cd_offset);
            for (const auto& prev : entries_)
                if (prev.name == e.name) fail(what, ": duplicate entry '", e.name, "'");
            entries_.push_back(std::move(e));
            pos += 46 + name_len + extra_len + comment_len;
        }
    }

    std::string path_;
    uint64_t file_size_ = 0;
    uint64_t cd_offset_ = 0;  // entries' data must end before the central directory
    std::vector<Entry> entries_;
};

// Reads every array of an archive.
inline std::map<std::string, NpyArray> read_npz(const std::string& path) {
    NpzFile f(path);
    std::map<std::string, NpyArray> out;
    for (const auto& n : f.names()) out.emplace(n, f.read(n));
    return out;
}

// The bytes of a stored (uncompressed) zip holding one "NAME.npy" entry per array, as np.savez writes.
inline std::vector<unsigned char> encode_npz(const std::vector<std::pair<std::string, NpyArray>>& arrays) {
    std::vector<unsigned char> out, cd;
    auto put = [](std::vector<unsigned char>& v, uint64_t x, int n) {
        for (int i = 0; i < n; ++i) v.push_back(static_cast<unsigned char>((x >> (8 * i)) & 0xFFu));
    };
    uint64_t count = 0;
    for (const auto& [name, array] : arrays) {
        const std::string entry = name + ".npy";
        if (entry.size() > 0xFFFF) fail("encode_npz: array name too long");
        const auto data = encode_npy(array);
        if (data.size() >= 0xFFFFFFFFu || out.size() >= 0xFFFFFFFFu)
            fail("encode_npz: archives of 4 GiB or more are not supported by the writer");
        const uint32_t crc = detail::crc32(data.data(), data.size());
        const uint64_t offset = out.size();
        put(out, 0x04034b50u, 4);
        put(out, 20, 2);  // version needed
        put(out, 0, 2);   // flags
        put(out, 0, 2);   // stored
        put(out, 0, 2);   // time
        put(out, 0x21, 2);  // date 1980-01-01
        put(out, crc, 4);
        put(out, data.size(), 4);
        put(out, data.size(), 4);
        put(out, entry.size(), 2);
        put(out, 0, 2);
        out.insert(out.end(), entry.begin(), entry.end());
        out.insert(out.end(), data.begin(), data.end());
        put(cd, 0x02014b50u, 4);
        put(cd, 20, 2);
        put(cd, 20, 2);
        put(cd, 0, 2);
        put(cd, 0, 2);
        put(cd, 0, 2);
        put(cd, 0x21, 2);
        put(cd, crc, 4);
        put(cd, data.size(), 4);
        put(cd, data.size(), 4);
        put(cd, entry.size(), 2);
        put(cd, 0, 2);  // extra
        put(cd, 0, 2);  // comment
        put(cd, 0, 2);  // disk
        put(cd, 0, 2);  // internal attributes
        put(cd, 0, 4);  // external attributes
        put(cd, offset, 4);
        cd.insert(cd.end(), entry.begin(), entry.end());
        ++count;
    }
    if (count >= 0xFFFF) fail("encode_npz: too many arrays (", count, ")");
    const uint64_t cd_offset = out.size();
    out.insert(out.end(), cd.begin(), cd.end());
    put(out, 0x06054b50u, 4);
    put(out, 0, 2);
    put(out, 0, 2);
    put(out, count, 2);
    put(out, count, 2);
    put(out, cd.size(), 4);
    put(out, cd_offset, 4);
    put(out, 0, 2);
    return out;
}

inline void write_npz(const std::string& path, const std::vector<std::pair<std::string, NpyArray>>& arrays) {
    write_file_bytes(path, encode_npz(arrays));
}

}  // namespace sparsepose::io
