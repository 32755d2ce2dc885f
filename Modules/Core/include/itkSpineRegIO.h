/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegIO_h
#define itkSpineRegIO_h

#include "SpineRegCoreExport.h"
#include "itkImageFileReader.h"
#include "itkImageFileWriter.h"
#include "itkImageRegionConstIterator.h"
#include "itkTransformBase.h"

#include <cmath>
#include <string>

namespace itk
{
namespace spinereg
{
/** A temporary name in the same folder, keeping the extension(s) so that ITK
 * picks the same ImageIO: "dir/ct.nii.gz" -> "dir/.ct.tmp12345.nii.gz". */
SpineRegCore_EXPORT std::string
                    TemporarySiblingName(const std::string & fileName);

/** Renames tmp onto fileName (atomic on POSIX); removes tmp and throws on failure. */
SpineRegCore_EXPORT void
CommitTemporaryFile(const std::string & tmp, const std::string & fileName);

/** Writes text to a temporary file, then renames it into place, so that a
 * failure never leaves a partial file under the final name. */
SpineRegCore_EXPORT void
WriteTextFileAtomic(const std::string & fileName, const std::string & content);

/** Writes any ITK transform (.tfm, .txt, .h5, .mat) atomically. */
SpineRegCore_EXPORT void
WriteTransformAtomic(const TransformBaseTemplate<double> * transform, const std::string & fileName);

/** True if the file exists and can be opened for reading. */
SpineRegCore_EXPORT bool
FileIsReadable(const std::string & fileName);

/** Creates a directory (and its parents); throws if it cannot. */
SpineRegCore_EXPORT void
MakeDirectories(const std::string & path);

/** Reads an image with ITK's IO factories; throws an ExceptionObject naming
 * the file and `what` when it is missing, unreadable or of another dimension. */
template <typename TImage>
typename TImage::Pointer
ReadImage(const std::string & fileName, const std::string & what = "image")
{
  if (!FileIsReadable(fileName))
  {
    itkGenericExceptionMacro(<< "cannot read " << what << " \"" << fileName << "\": no such readable file");
  }
  auto reader = ImageFileReader<TImage>::New();
  reader->SetFileName(fileName);
  try
  {
    reader->UpdateOutputInformation();
    auto io = reader->GetImageIO();
    if (io && io->GetNumberOfDimensions() > TImage::ImageDimension)
    {
      // ITK would silently read the first slice or volume; refuse instead.
      unsigned extra = 1;
      for (unsigned d = TImage::ImageDimension; d < io->GetNumberOfDimensions(); ++d)
      {
        extra *= io->GetDimensions(d);
      }
      if (extra > 1)
      {
        itkGenericExceptionMacro(<< what << " \"" << fileName << "\" has " << io->GetNumberOfDimensions()
                                 << " dimensions; a " << TImage::ImageDimension << "D image is needed");
      }
    }
    if (io && io->GetNumberOfDimensions() < TImage::ImageDimension)
    {
      itkGenericExceptionMacro(<< what << " \"" << fileName << "\" has " << io->GetNumberOfDimensions()
                               << " dimensions; a " << TImage::ImageDimension << "D image is needed");
    }
    reader->Update();
  }
  catch (const ExceptionObject & e)
  {
    const std::string d = e.GetDescription();
    if (d.find(fileName) != std::string::npos && d.find(what) != std::string::npos)
    {
      throw;
    }
    itkGenericExceptionMacro(<< "cannot read " << what << " \"" << fileName << "\": " << d);
  }
  typename TImage::Pointer image = reader->GetOutput();
  image->DisconnectPipeline();
  return image;
}

/** Writes an image atomically (temporary file, then rename), with compression. */
template <typename TImage>
void
WriteImageAtomic(const TImage * image, const std::string & fileName)
{
  const std::string tmp = TemporarySiblingName(fileName);
  try
  {
    auto writer = ImageFileWriter<TImage>::New();
    writer->SetInput(image);
    writer->SetFileName(tmp);
    writer->SetUseCompression(true);
    writer->Update();
  }
  catch (const ExceptionObject & e)
  {
    std::remove(tmp.c_str());
    itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\": " << e.GetDescription());
  }
  CommitTemporaryFile(tmp, fileName);
}

/** Throws unless the image has at least one pixel and every pixel is finite. */
template <typename TImage>
void
CheckImageIsUsable(const TImage * image, const std::string & what)
{
  if (!image)
  {
    itkGenericExceptionMacro(<< what << " is null");
  }
  const auto region = image->GetBufferedRegion();
  if (region.GetNumberOfPixels() == 0)
  {
    itkGenericExceptionMacro(<< what << " is empty (0 pixels)");
  }
  for (unsigned d = 0; d < TImage::ImageDimension; ++d)
  {
    if (!(image->GetSpacing()[d] > 0.0) || !std::isfinite(image->GetSpacing()[d]))
    {
      itkGenericExceptionMacro(<< what << " has a non-positive or non-finite spacing");
    }
  }
  const auto * p = image->GetBufferPointer();
  const auto   n = region.GetNumberOfPixels();
  for (SizeValueType k = 0; k < n; ++k)
  {
    if (!std::isfinite(static_cast<double>(p[k])))
    {
      itkGenericExceptionMacro(<< what << " contains a non-finite value (NaN or infinity) at pixel offset " << k);
    }
  }
}

} // namespace spinereg
} // namespace itk

#endif
