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
#include "itkImage.h"
#include "itkImageFileWriter.h"
#include "itkImageRegionConstIterator.h"
#include "itkTransformBase.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <type_traits>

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

/** Writes a multi-file output (a case, a result folder) so that it appears as
 * a whole or not at all: `write` fills a fresh temporary folder beside
 * `directory`; then a new `directory` is that folder renamed, and an existing
 * one receives its files by rename, each replacing its namesake (other files
 * there are kept). When `write` throws, the temporary folder is removed and
 * nothing appears. */
SpineRegCore_EXPORT void
WriteDirectoryAtomic(const std::string & directory, const std::function<void(const std::string & folder)> & write);

/** True if the file exists and can be opened for reading. */
SpineRegCore_EXPORT bool
FileIsReadable(const std::string & fileName);

/** Creates a directory (and its parents); throws if it cannot. */
SpineRegCore_EXPORT void
MakeDirectories(const std::string & path);

/** The DICOM series that ReadImage or ReadDICOMSeries read from a folder. */
struct DICOMSeriesInfo
{
  std::string SeriesIdentifier; // GDCMSeriesFileNames' identifier (SeriesInstanceUID + details)
  std::string Description;      // SeriesDescription (0008|103e), may be empty
  unsigned    NumberOfSeries{ 0 };
  unsigned    NumberOfSlices{ 0 };
  double      SliceSpacing{ 0.0 }; // mm, between slice positions along the slice normal
};

/** Reads one DICOM series of a folder (not its sub-folders) as a 3D float
 * image, the modality's rescale (slope, intercept) applied, so a CT is in HU.
 * `seriesIdentifier` picks a series by its identifier or a unique prefix of
 * it (the SeriesInstanceUID); empty picks the series with the most slices.
 * Throws an ExceptionObject when the folder holds no series, when the
 * identifier matches none or several, and when the slices do not form one
 * regular grid: different orientations, two slices at one position, spacing
 * that varies (missing slices) or slice positions off the slice normal
 * (gantry tilt). */
SpineRegCore_EXPORT Image<float, 3>::Pointer
                    ReadDICOMSeries(const std::string & directory,
                                    const std::string & seriesIdentifier = std::string(),
                                    DICOMSeriesInfo *   info = nullptr);

/** Throws unless the file holds all the pixel data its header announces
 * (`io` has read the header): a gzip stream (.nii.gz) must be complete with a
 * correct checksum, a MetaImage's (compressed) data and an uncompressed
 * NIfTI's data as long as the header says. Other formats are left to their
 * readers. */
SpineRegCore_EXPORT void
CheckImageFileIsComplete(const std::string & fileName, const ImageIOBase & io, const std::string & what);

/** An ExceptionObject's description as one line for a user: ITK's "ITK
 * ERROR: Class(0x...): " prefixes and line breaks removed. */
SpineRegCore_EXPORT std::string
                    OneLineMessage(const std::string & description);

namespace detail
{
/** ReadImage's steps that need no pixel type: checks that the file or folder
 * is there and not empty, and turns ITK's messages into ours. */
SpineRegCore_EXPORT void
CheckImageInputExists(const std::string & fileName, const std::string & what);
[[noreturn]] SpineRegCore_EXPORT void
RethrowReadError(const ExceptionObject & e, const std::string & fileName, const std::string & what);
SpineRegCore_EXPORT bool
IsDirectory(const std::string & fileName);
SpineRegCore_EXPORT bool
IsFloatingComponent(IOComponentEnum type);

/** A float image as TImage: copied for a float type, else each value
 * checked to be an integer TImage's pixel type can hold. */
template <typename TImage, unsigned VDimension>
typename TImage::Pointer
ConvertPixels(const Image<float, VDimension> * source, const std::string & fileName, const std::string & what)
{
  using PixelType = typename TImage::PixelType;
  auto out = TImage::New();
  out->CopyInformation(source);
  out->SetRegions(source->GetBufferedRegion());
  out->Allocate();
  const float * in = source->GetBufferPointer();
  PixelType *   o = out->GetBufferPointer();
  const auto    n = source->GetBufferedRegion().GetNumberOfPixels();
  for (SizeValueType k = 0; k < n; ++k)
  {
    const double v = in[k];
    if (std::is_integral<PixelType>::value &&
        (v != std::floor(v) || v < static_cast<double>(std::numeric_limits<PixelType>::lowest()) ||
         v > static_cast<double>(std::numeric_limits<PixelType>::max())))
    {
      itkGenericExceptionMacro(<< what << " \"" << fileName << "\" holds the value " << v << " at pixel offset " << k
                               << ": a " << what << " needs integers from "
                               << static_cast<double>(std::numeric_limits<PixelType>::lowest()) << " to "
                               << static_cast<double>(std::numeric_limits<PixelType>::max()));
    }
    o[k] = static_cast<PixelType>(v);
  }
  return out;
}
} // namespace detail

/** Reads an image with ITK's IO factories, or a 3D image from a folder of
 * DICOM slices (ReadDICOMSeries; `info`, when given, says which series).
 * Throws an ExceptionObject naming the file and `what` when it is missing,
 * empty, unreadable, truncated (CheckImageFileIsComplete), of another
 * dimension, or, for an integer pixel type (a label map), holds values that
 * are not integers of that type. */
template <typename TImage>
typename TImage::Pointer
ReadImage(const std::string & fileName,
          const std::string & what = "image",
          const std::string & seriesIdentifier = std::string(),
          DICOMSeriesInfo *   info = nullptr)
{
  using PixelType = typename TImage::PixelType;
  constexpr unsigned Dimension = TImage::ImageDimension;
  detail::CheckImageInputExists(fileName, what);
  try
  {
    if (detail::IsDirectory(fileName))
    {
      if constexpr (Dimension == 3)
      {
        auto volume = ReadDICOMSeries(fileName, seriesIdentifier, info);
        return detail::ConvertPixels<TImage>(volume.GetPointer(), fileName, what);
      }
      else
      {
        itkGenericExceptionMacro(<< what << " \"" << fileName << "\" is a folder: a DICOM series is a 3D image; a "
                                 << Dimension << "D " << what << " is one file");
      }
    }
    auto reader = ImageFileReader<TImage>::New();
    reader->SetFileName(fileName);
    reader->UpdateOutputInformation();
    auto io = reader->GetImageIO();
    if (io && io->GetNumberOfDimensions() > Dimension)
    {
      // ITK would silently read the first slice or volume; refuse instead.
      unsigned extra = 1;
      for (unsigned d = Dimension; d < io->GetNumberOfDimensions(); ++d)
      {
        extra *= io->GetDimensions(d);
      }
      if (extra > 1)
      {
        itkGenericExceptionMacro(<< what << " \"" << fileName << "\" has " << io->GetNumberOfDimensions()
                                 << " dimensions; a " << Dimension << "D image is needed");
      }
    }
    if (io && io->GetNumberOfDimensions() < Dimension)
    {
      itkGenericExceptionMacro(<< what << " \"" << fileName << "\" has " << io->GetNumberOfDimensions()
                               << " dimensions; a " << Dimension << "D image is needed");
    }
    if (!io)
    {
      itkGenericExceptionMacro(<< "cannot read " << what << " \"" << fileName
                               << "\": no ITK image reader recognises it");
    }
    CheckImageFileIsComplete(fileName, *io, what);
    if (std::is_integral<PixelType>::value && detail::IsFloatingComponent(io->GetComponentType()))
    {
      // A label map stored as floats: read the floats and check that each is a label.
      auto floats = ImageFileReader<Image<float, Dimension>>::New();
      floats->SetFileName(fileName);
      floats->Update();
      return detail::ConvertPixels<TImage>(floats->GetOutput(), fileName, what);
    }
    reader->Update();
    typename TImage::Pointer image = reader->GetOutput();
    image->DisconnectPipeline();
    return image;
  }
  catch (const ExceptionObject & e)
  {
    detail::RethrowReadError(e, fileName, what);
  }
}

/** Writes an image atomically (temporary file, then rename), compressed
 * unless `compress` is false (where the format leaves it to the writer). */
template <typename TImage>
void
WriteImageAtomic(const TImage * image, const std::string & fileName, bool compress = true)
{
  const std::string tmp = TemporarySiblingName(fileName);
  try
  {
    auto writer = ImageFileWriter<TImage>::New();
    writer->SetInput(image);
    writer->SetFileName(tmp);
    writer->SetUseCompression(compress);
    writer->Update();
  }
  catch (const ExceptionObject & e)
  {
    std::remove(tmp.c_str());
    itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\": " << e.GetDescription());
  }
  CommitTemporaryFile(tmp, fileName);
}

/** Throws unless the image has at least one pixel, a positive finite spacing
 * and (unless `checkValues` is false, for a consumer that checks each value
 * as it reads it anyway) every pixel finite. */
template <typename TImage>
void
CheckImageIsUsable(const TImage * image, const std::string & what, bool checkValues = true)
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
  using PixelType = typename TImage::PixelType;
  // Integers are always finite. Floats: chunks without an early exit (the
  // compiler vectorises them), the first bad chunk searched for the offset, so
  // that a pass over a CT costs about what reading it from memory does.
  if constexpr (std::is_floating_point<PixelType>::value)
  {
    if (!checkValues)
    {
      return;
    }
    const PixelType *       p = image->GetBufferPointer();
    const SizeValueType     n = region.GetNumberOfPixels();
    constexpr SizeValueType chunk = 4096;
    for (SizeValueType k0 = 0; k0 < n; k0 += chunk)
    {
      const SizeValueType k1 = std::min<SizeValueType>(n, k0 + chunk);
      unsigned int        bad = 0;
      for (SizeValueType k = k0; k < k1; ++k)
      {
        bad |= !(std::abs(p[k]) <= std::numeric_limits<PixelType>::max()); // NaN and infinity
      }
      for (SizeValueType k = k0; bad != 0 && k < k1; ++k)
      {
        if (!std::isfinite(p[k]))
        {
          itkGenericExceptionMacro(<< what << " contains a non-finite value (NaN or infinity) at pixel offset " << k);
        }
      }
    }
  }
}

} // namespace spinereg
} // namespace itk

#endif
