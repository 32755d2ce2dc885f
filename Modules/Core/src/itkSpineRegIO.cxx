/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegIO.h"
#include "itkTransformFileWriter.h"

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

} // namespace spinereg
} // namespace itk
