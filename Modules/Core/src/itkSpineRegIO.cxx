/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegIO.h"
#include "itkGDCMImageIO.h"
#include "itkGDCMSeriesFileNames.h"
#include "itkImageSeriesReader.h"
#include "itkMetaDataObject.h"
#include "itkTransformFileWriter.h"
#include "itk_zlib.h"

#include <algorithm>
#include <cstdint>
#include <regex>
#include <vector>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

namespace itk
{
namespace spinereg
{
std::string
TemporarySiblingName(const std::string & fileName)
{
  static std::atomic<unsigned> counter{ 0 };
  const std::filesystem::path  p(fileName);
  const std::string            name = p.filename().string();
  // Keep every extension ("ct.nii.gz" -> stem "ct", extension ".nii.gz").
  const auto         dot = name.find('.', 1);
  const std::string  stem = dot == std::string::npos ? name : name.substr(0, dot);
  const std::string  ext = dot == std::string::npos ? std::string() : name.substr(dot);
  std::ostringstream tmp;
  tmp << "." << stem << ".tmp" << ::getpid() << "_" << counter++ << ext;
  return (p.parent_path() / tmp.str()).string();
}

void
CommitTemporaryFile(const std::string & tmp, const std::string & fileName)
{
  if (std::rename(tmp.c_str(), fileName.c_str()) != 0)
  {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\": " << why);
  }
}

void
WriteTextFileAtomic(const std::string & fileName, const std::string & content)
{
  const std::string tmp = TemporarySiblingName(fileName);
  {
    std::ofstream out(tmp, std::ios::binary);
    if (!out)
    {
      itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\": cannot create a file in its folder");
    }
    out << content;
    out.close();
    if (!out)
    {
      std::remove(tmp.c_str());
      itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\": write failed");
    }
  }
  CommitTemporaryFile(tmp, fileName);
}

void
WriteTransformAtomic(const TransformBaseTemplate<double> * transform, const std::string & fileName)
{
  if (!transform)
  {
    itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\": no transform");
  }
  const std::string tmp = TemporarySiblingName(fileName);
  try
  {
    auto writer = TransformFileWriterTemplate<double>::New();
    writer->SetInput(transform);
    writer->SetFileName(tmp);
    writer->Update();
  }
  catch (const ExceptionObject & e)
  {
    std::remove(tmp.c_str());
    itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\": " << e.GetDescription());
  }
  CommitTemporaryFile(tmp, fileName);
}

void
WriteDirectoryAtomic(const std::string & directory, const std::function<void(const std::string & folder)> & write)
{
  namespace fs = std::filesystem;
  fs::path target(directory);
  if (target.filename().empty())
  {
    target = target.parent_path(); // "case/" -> "case"
  }
  const fs::path parent = target.has_parent_path() ? target.parent_path() : fs::path(".");
  MakeDirectories(parent.string());
  const fs::path  tmp = TemporarySiblingName(target.string());
  std::error_code ec;
  fs::remove_all(tmp, ec);
  MakeDirectories(tmp.string());
  try
  {
    write(tmp.string());
  }
  catch (...)
  {
    fs::remove_all(tmp, ec);
    throw;
  }
  if (!fs::exists(target, ec))
  {
    fs::rename(tmp, target, ec);
    if (ec)
    {
      fs::remove_all(tmp);
      itkGenericExceptionMacro(<< "cannot write \"" << target.string() << "\": " << ec.message());
    }
    return;
  }
  if (!fs::is_directory(target, ec))
  {
    fs::remove_all(tmp, ec);
    itkGenericExceptionMacro(<< "cannot write the folder \"" << target.string() << "\": a file of that name exists");
  }
  // An existing folder: each new file (or sub-folder) renamed into it.
  for (const auto & entry : fs::directory_iterator(tmp))
  {
    const fs::path destination = target / entry.path().filename();
    if (fs::is_directory(entry.path()) && fs::exists(destination))
    {
      fs::remove_all(destination, ec);
    }
    fs::rename(entry.path(), destination, ec);
    if (ec)
    {
      fs::remove_all(tmp);
      itkGenericExceptionMacro(<< "cannot write \"" << destination.string() << "\": " << ec.message());
    }
  }
  fs::remove_all(tmp, ec);
}

bool
FileIsReadable(const std::string & fileName)
{
  std::error_code ec;
  if (!std::filesystem::exists(fileName, ec))
  {
    return false;
  }
  if (std::filesystem::is_directory(fileName, ec))
  {
    // A DICOM series folder is readable through GDCM.
    return true;
  }
  std::ifstream in(fileName, std::ios::binary);
  return static_cast<bool>(in);
}

void
MakeDirectories(const std::string & path)
{
  std::error_code ec;
  std::filesystem::create_directories(path, ec);
  if (ec || !std::filesystem::is_directory(path))
  {
    itkGenericExceptionMacro(<< "cannot create directory \"" << path << "\"" << (ec ? ": " + ec.message() : ""));
  }
}


namespace
{
std::string
lowerCase(std::string s)
{
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

bool
endsWith(const std::string & s, const std::string & tail)
{
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

std::uintmax_t
fileSize(const std::string & fileName)
{
  std::error_code ec;
  const auto      n = std::filesystem::file_size(fileName, ec);
  return ec ? 0 : n;
}

[[noreturn]] void
throwIncomplete(const std::string & what, const std::string & fileName, const std::string & detail)
{
  itkGenericExceptionMacro(<< what << " \"" << fileName << "\" is truncated or corrupt: " << detail);
}

/** Decompresses a whole gzip file; returns the number of bytes it holds and
 * throws when the stream ends early or its checksum is wrong. */
std::uint64_t
gzipStreamLength(const std::string & fileName, const std::string & what)
{
  gzFile f = gzopen(fileName.c_str(), "rb");
  if (!f)
  {
    throwIncomplete(what, fileName, "cannot open its gzip stream");
  }
  std::vector<char> buffer(1 << 20);
  std::uint64_t     total = 0;
  for (;;)
  {
    const int n = gzread(f, buffer.data(), static_cast<unsigned>(buffer.size()));
    if (n < 0)
    {
      int               code = Z_OK;
      const std::string why = gzerror(f, &code);
      gzclose(f);
      throwIncomplete(
        what, fileName, "its gzip stream is damaged after " + std::to_string(total) + " bytes (" + why + ")");
    }
    if (n == 0)
    {
      break;
    }
    total += static_cast<std::uint64_t>(n);
  }
  int               code = Z_OK;
  const std::string why = gzerror(f, &code);
  gzclose(f);
  if (code != Z_OK)
  {
    throwIncomplete(
      what, fileName, "its gzip stream ends early after " + std::to_string(total) + " bytes (" + why + ")");
  }
  return total;
}

/** The NIfTI header's data offset (vox_offset), from the first 540 bytes
 * of a .nii (or decompressed .nii.gz); 0 if it is not a NIfTI header. */
std::uint64_t
niftiDataOffset(const unsigned char * h, size_t n)
{
  if (n < 4)
  {
    return 0;
  }
  auto read32 = [&](size_t at, bool swap) {
    std::uint32_t v = 0;
    std::memcpy(&v, h + at, 4);
    return swap ? __builtin_bswap32(v) : v;
  };
  auto read64 = [&](size_t at, bool swap) {
    std::uint64_t v = 0;
    std::memcpy(&v, h + at, 8);
    return swap ? __builtin_bswap64(v) : v;
  };
  for (bool swap : { false, true })
  {
    const std::uint32_t size = read32(0, swap);
    if (size == 348 && n >= 112)
    {
      const std::uint32_t bits = read32(108, swap);
      float               offset = 0.0f;
      std::memcpy(&offset, &bits, 4);
      return offset > 0.0f ? static_cast<std::uint64_t>(offset) : 0;
    }
    if (size == 540 && n >= 176)
    {
      return read64(168, swap);
    }
  }
  return 0;
}

std::vector<unsigned char>
readHead(const std::string & fileName, bool gzip, size_t n)
{
  std::vector<unsigned char> head(n);
  size_t                     got = 0;
  if (gzip)
  {
    gzFile f = gzopen(fileName.c_str(), "rb");
    if (f)
    {
      const int r = gzread(f, head.data(), static_cast<unsigned>(n));
      got = r > 0 ? static_cast<size_t>(r) : 0;
      gzclose(f);
    }
  }
  else
  {
    std::ifstream in(fileName, std::ios::binary);
    in.read(reinterpret_cast<char *>(head.data()), static_cast<std::streamsize>(n));
    got = static_cast<size_t>(in.gcount());
  }
  head.resize(got);
  return head;
}

/** Inflates a zlib stream that starts `offset` bytes into the file; returns
 * the bytes it holds, throws when it ends early or is damaged. */
std::uint64_t
zlibStreamLength(const std::string & fileName, std::uint64_t offset, const std::string & what)
{
  std::ifstream in(fileName, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(offset));
  z_stream z{};
  if (inflateInit(&z) != Z_OK)
  {
    throwIncomplete(what, fileName, "cannot inflate its compressed data");
  }
  std::vector<unsigned char> input(1 << 20), output(1 << 20);
  std::uint64_t              total = 0;
  int                        status = Z_OK;
  while (status != Z_STREAM_END)
  {
    if (z.avail_in == 0)
    {
      in.read(reinterpret_cast<char *>(input.data()), static_cast<std::streamsize>(input.size()));
      z.avail_in = static_cast<uInt>(in.gcount());
      z.next_in = input.data();
      if (z.avail_in == 0)
      {
        break;
      }
    }
    z.avail_out = static_cast<uInt>(output.size());
    z.next_out = output.data();
    status = inflate(&z, Z_NO_FLUSH);
    total += output.size() - z.avail_out;
    if (status != Z_OK && status != Z_STREAM_END && status != Z_BUF_ERROR)
    {
      inflateEnd(&z);
      throwIncomplete(what,
                      fileName,
                      "its compressed data is damaged after " + std::to_string(total) + " bytes (" +
                        (z.msg ? z.msg : "inflate error") + ")");
    }
  }
  inflateEnd(&z);
  if (status != Z_STREAM_END)
  {
    throwIncomplete(what, fileName, "its compressed data ends early after " + std::to_string(total) + " bytes");
  }
  return total;
}

/** MetaImage header fields that say where the pixel data lies. */
struct MetaImageLayout
{
  bool          Compressed{ false };
  std::string   DataFile;
  std::uint64_t DataStart{ 0 }; // byte after the ElementDataFile line (LOCAL data)
  long long     HeaderSize{ 0 };
};

MetaImageLayout
readMetaImageLayout(const std::string & fileName)
{
  MetaImageLayout layout;
  std::ifstream   in(fileName, std::ios::binary);
  std::string     line;
  while (std::getline(in, line))
  {
    const auto eq = line.find('=');
    if (eq == std::string::npos)
    {
      continue;
    }
    auto trim = [](std::string s) {
      const auto b = s.find_first_not_of(" \t\r");
      const auto e = s.find_last_not_of(" \t\r");
      return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
    };
    const std::string key = trim(line.substr(0, eq));
    const std::string value = trim(line.substr(eq + 1));
    if (key == "CompressedData")
    {
      layout.Compressed = lowerCase(value) == "true";
    }
    else if (key == "HeaderSize")
    {
      layout.HeaderSize = std::atoll(value.c_str());
    }
    else if (key == "ElementDataFile")
    {
      layout.DataFile = value;
      layout.DataStart = static_cast<std::uint64_t>(in.tellg());
      break;
    }
  }
  return layout;
}

void
checkMetaImage(const std::string & fileName, std::uint64_t expected, const std::string & what)
{
  const MetaImageLayout layout = readMetaImageLayout(fileName);
  std::string           dataFile;
  std::uint64_t         start = 0;
  if (layout.DataFile == "LOCAL")
  {
    dataFile = fileName;
    start = layout.DataStart;
  }
  else if (!layout.DataFile.empty() && layout.DataFile != "LIST" && layout.DataFile.find('%') == std::string::npos &&
           layout.DataFile.find(' ') == std::string::npos)
  {
    const std::filesystem::path p(layout.DataFile);
    dataFile = p.is_absolute() ? p.string() : (std::filesystem::path(fileName).parent_path() / p).string();
    start = layout.HeaderSize > 0 ? static_cast<std::uint64_t>(layout.HeaderSize) : 0;
  }
  else
  {
    return; // a list of slice files or a pattern: left to MetaIO
  }
  if (layout.Compressed)
  {
    const std::uint64_t n = zlibStreamLength(dataFile, start, what);
    if (n < expected)
    {
      throwIncomplete(what,
                      fileName,
                      "its compressed data holds " + std::to_string(n) + " of the " + std::to_string(expected) +
                        " bytes of pixel data its header announces");
    }
    return;
  }
  const std::uint64_t size = fileSize(dataFile);
  if (layout.HeaderSize < 0)
  {
    start = size >= expected ? size - expected : 0; // HeaderSize = -1: the data are the file's last bytes
  }
  if (size < start + expected)
  {
    throwIncomplete(what,
                    fileName,
                    "it holds " + std::to_string(size > start ? size - start : 0) + " of the " +
                      std::to_string(expected) + " bytes of pixel data its header announces");
  }
}

void
checkNifti(const std::string & fileName, std::uint64_t expected, const std::string & what)
{
  const std::string lower = lowerCase(fileName);
  const bool        gzip = endsWith(lower, ".gz");
  if (endsWith(lower, ".hdr") || endsWith(lower, ".hdr.gz"))
  {
    return; // an .hdr/.img pair: left to the NIfTI reader
  }
  const auto          head = readHead(fileName, gzip, 540);
  const std::uint64_t offset = niftiDataOffset(head.data(), head.size());
  if (offset == 0)
  {
    return;
  }
  const std::uint64_t n = gzip ? gzipStreamLength(fileName, what) : fileSize(fileName);
  if (n < offset + expected)
  {
    throwIncomplete(what,
                    fileName,
                    std::string(gzip ? "its gzip stream holds " : "it holds ") +
                      std::to_string(n > offset ? n - offset : 0) + " of the " + std::to_string(expected) +
                      " bytes of pixel data its header announces");
  }
}

/** Parses DICOM's "a\b\c" decimal string. */
std::vector<double>
dicomNumbers(const MetaDataDictionary & dict, const std::string & tag)
{
  std::string value;
  if (!ExposeMetaData<std::string>(dict, tag, value))
  {
    return {};
  }
  std::replace(value.begin(), value.end(), '\\', ' ');
  std::istringstream  in(value);
  std::vector<double> v;
  double              x = 0.0;
  while (in >> x)
  {
    v.push_back(x);
  }
  return v;
}

std::string
dicomText(const MetaDataDictionary & dict, const std::string & tag)
{
  std::string value;
  ExposeMetaData<std::string>(dict, tag, value);
  const auto e = value.find_last_not_of(" \0", std::string::npos, 2);
  return e == std::string::npos ? std::string() : value.substr(0, e + 1);
}
} // namespace

Image<float, 3>::Pointer
ReadDICOMSeries(const std::string & directory, const std::string & seriesIdentifier, DICOMSeriesInfo * info)
{
  auto names = GDCMSeriesFileNames::New();
  names->SetUseSeriesDetails(true);
  names->SetDirectory(directory);
  const std::vector<std::string> series = names->GetSeriesUIDs();
  if (series.empty())
  {
    itkGenericExceptionMacro(<< "the folder \"" << directory << "\" holds no DICOM series");
  }
  std::string chosen;
  size_t      most = 0;
  if (!seriesIdentifier.empty())
  {
    std::vector<std::string> matches;
    for (const auto & s : series)
    {
      if (s == seriesIdentifier)
      {
        matches = { s };
        break;
      }
      if (s.rfind(seriesIdentifier, 0) == 0)
      {
        matches.push_back(s);
      }
    }
    if (matches.size() != 1)
    {
      std::ostringstream m;
      m << (matches.empty() ? "no" : "more than one") << " DICOM series of \"" << directory << "\" is \""
        << seriesIdentifier << "\"; the folder holds:";
      for (const auto & s : series)
      {
        m << " " << s << " (" << names->GetFileNames(s).size() << " slices)";
      }
      itkGenericExceptionMacro(<< m.str());
    }
    chosen = matches.front();
  }
  else
  {
    for (const auto & s : series)
    {
      const size_t n = names->GetFileNames(s).size();
      if (n > most)
      {
        most = n;
        chosen = s;
      }
    }
  }
  const std::vector<std::string> files = names->GetFileNames(chosen);
  using ReaderType = ImageSeriesReader<Image<float, 3>>;
  auto reader = ReaderType::New();
  auto io = GDCMImageIO::New();
  reader->SetImageIO(io);
  reader->SetFileNames(files);
  reader->MetaDataDictionaryArrayUpdateOn();
  reader->Update();
  Image<float, 3>::Pointer volume = reader->GetOutput();
  volume->DisconnectPipeline();

  // The slices must form one regular grid: ITK's series reader only warns.
  const auto * dicts = reader->GetMetaDataDictionaryArray();
  const size_t n = files.size();
  const auto   orientation0 = dicts->empty() ? std::vector<double>() : dicomNumbers(*(*dicts)[0], "0020|0037");
  if (orientation0.size() != 6)
  {
    itkGenericExceptionMacro(<< "DICOM series \"" << chosen << "\" of \"" << directory
                             << "\" has no image orientation (0020|0037): it is not a CT/MR-like image series");
  }
  Vector<double, 3> row, column;
  for (unsigned d = 0; d < 3; ++d)
  {
    row[d] = orientation0[d];
    column[d] = orientation0[3 + d];
  }
  Vector<double, 3> normal = CrossProduct(row, column);
  if (normal.GetNorm() < 0.5)
  {
    itkGenericExceptionMacro(<< "DICOM series \"" << chosen << "\" of \"" << directory
                             << "\" has a degenerate image orientation");
  }
  normal.Normalize();
  std::vector<Vector<double, 3>> positions;
  for (size_t k = 0; k < n && k < dicts->size(); ++k)
  {
    const auto o = dicomNumbers(*(*dicts)[k], "0020|0037");
    double     diff = 0.0;
    for (size_t d = 0; d < 6 && o.size() == 6; ++d)
    {
      diff = std::max(diff, std::abs(o[d] - orientation0[d]));
    }
    if (o.size() != 6 || diff > 1e-4)
    {
      itkGenericExceptionMacro(<< "DICOM series \"" << chosen << "\" of \"" << directory
                               << "\": the slices have different orientations (file \"" << files[k] << "\")");
    }
    const auto p = dicomNumbers(*(*dicts)[k], "0020|0032");
    if (p.size() != 3)
    {
      itkGenericExceptionMacro(<< "DICOM series \"" << chosen << "\" of \"" << directory << "\": the file \""
                               << files[k] << "\" has no image position (0020|0032)");
    }
    positions.push_back(Vector<double, 3>(p.data()));
  }
  double spacing = 0.0;
  if (n > 1)
  {
    double lo = std::numeric_limits<double>::max(), hi = -lo, tilt = 0.0;
    for (size_t k = 0; k + 1 < positions.size(); ++k)
    {
      const Vector<double, 3> step = positions[k + 1] - positions[k];
      const double            along = step * normal;
      lo = std::min(lo, std::abs(along));
      hi = std::max(hi, std::abs(along));
      tilt = std::max(tilt, (step - normal * along).GetNorm() / std::max(std::abs(along), 1e-9));
    }
    if (lo < 1e-3)
    {
      itkGenericExceptionMacro(<< "DICOM series \"" << chosen << "\" of \"" << directory
                               << "\": two slices lie at the same position (a mixed or duplicated series)");
    }
    if (tilt > 1e-3)
    {
      itkGenericExceptionMacro(<< "DICOM series \"" << chosen << "\" of \"" << directory
                               << "\": the slice positions are not along the slice normal (gantry tilt of "
                               << std::atan(tilt) * 180.0 / Math::pi
                               << " deg); resample it to an orthogonal grid first");
    }
    if (hi - lo > 0.01 * hi + 1e-3)
    {
      itkGenericExceptionMacro(<< "DICOM series \"" << chosen << "\" of \"" << directory
                               << "\": the slice spacing varies from " << lo << " to " << hi
                               << " mm (missing slices?)");
    }
    spacing = (positions.back() - positions.front()).GetNorm() / static_cast<double>(n - 1);
    // The grid ITK built must put every slice where its file says.
    for (size_t k = 0; k < positions.size(); ++k)
    {
      Image<float, 3>::IndexType index = volume->GetLargestPossibleRegion().GetIndex();
      index[2] += static_cast<IndexValueType>(k);
      Image<float, 3>::PointType point;
      volume->TransformIndexToPhysicalPoint(index, point);
      if ((point.GetVectorFromOrigin() - positions[k]).GetNorm() > 0.01 * spacing + 1e-3)
      {
        itkGenericExceptionMacro(<< "DICOM series \"" << chosen << "\" of \"" << directory
                                 << "\": the slices could not be stacked in position order");
      }
    }
  }
  if (info)
  {
    info->SeriesIdentifier = chosen;
    info->Description = dicts->empty() ? std::string() : dicomText(*(*dicts)[0], "0008|103e");
    info->NumberOfSeries = static_cast<unsigned>(series.size());
    info->NumberOfSlices = static_cast<unsigned>(n);
    info->SliceSpacing = spacing;
  }
  return volume;
}

void
CheckImageFileIsComplete(const std::string & fileName, const ImageIOBase & io, const std::string & what)
{
  const std::string   name = io.GetNameOfClass();
  const std::uint64_t expected = static_cast<std::uint64_t>(io.GetImageSizeInBytes());
  if (name == "NiftiImageIO")
  {
    checkNifti(fileName, expected, what);
  }
  else if (name == "MetaImageIO")
  {
    checkMetaImage(fileName, expected, what);
  }
}

std::string
OneLineMessage(const std::string & description)
{
  std::string s = description;
  std::replace(s.begin(), s.end(), '\n', ' ');
  std::replace(s.begin(), s.end(), '\r', ' ');
  // "ITK ERROR: NrrdImageIO(0x55...): " and "ITK ERROR: " prefixes, anywhere.
  static const std::regex prefix("ITK ERROR: ([A-Za-z0-9_:]+\\(0x[0-9a-fA-F]+\\): )?");
  s = std::regex_replace(s, prefix, "");
  static const std::regex spaces(" {2,}");
  s = std::regex_replace(s, spaces, " ");
  while (!s.empty() && s.back() == ' ')
  {
    s.pop_back();
  }
  while (!s.empty() && s.front() == ' ')
  {
    s.erase(s.begin());
  }
  return s;
}

namespace detail
{
bool
IsDirectory(const std::string & fileName)
{
  std::error_code ec;
  return std::filesystem::is_directory(fileName, ec);
}

bool
IsFloatingComponent(IOComponentEnum type)
{
  return type == IOComponentEnum::FLOAT || type == IOComponentEnum::DOUBLE;
}

void
CheckImageInputExists(const std::string & fileName, const std::string & what)
{
  if (!FileIsReadable(fileName))
  {
    itkGenericExceptionMacro(<< "cannot read " << what << " \"" << fileName << "\": no such readable file or folder");
  }
  if (!IsDirectory(fileName) && fileSize(fileName) == 0)
  {
    itkGenericExceptionMacro(<< "cannot read " << what << " \"" << fileName << "\": the file is empty (0 bytes)");
  }
}

void
RethrowReadError(const ExceptionObject & e, const std::string & fileName, const std::string & what)
{
  const std::string d = OneLineMessage(e.GetDescription());
  if (d.find(fileName) != std::string::npos && d.find(what) != std::string::npos)
  {
    itkGenericExceptionMacro(<< d);
  }
  if (d.find("Could not create IO object") != std::string::npos)
  {
    itkGenericExceptionMacro(<< "cannot read " << what << " \"" << fileName
                             << "\": no ITK image reader recognises it (unknown format, or a damaged header)");
  }
  itkGenericExceptionMacro(<< "cannot read " << what << " \"" << fileName << "\": " << d);
}
} // namespace detail

} // namespace spinereg
} // namespace itk
