/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// ReadImage on what a clinic has: DICOM series (written here with ITK's
// GDCMImageIO, slice by slice, as a scanner stores them), truncated files,
// label maps stored as floats.
#include "itkSpineRegIO.h"
#include "itkGDCMImageIO.h"
#include "itkMetaDataObject.h"

#include "gtest/gtest.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

namespace
{
using VolumeType = itk::Image<float, 3>;
namespace fs = std::filesystem;

/** A fresh temporary folder, removed with the test. */
class TempFolder
{
public:
  explicit TempFolder(const std::string & name)
  {
    m_Path = fs::temp_directory_path() / ("spinereg_io_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(m_Path);
    fs::create_directories(m_Path);
  }
  ~TempFolder() { fs::remove_all(m_Path); }
  std::string
  operator/(const std::string & name) const
  {
    return (m_Path / name).string();
  }
  std::string
  Path() const
  {
    return m_Path.string();
  }

private:
  fs::path m_Path;
};

/** A volume of integer HU values with an oblique direction and anisotropic spacing. */
VolumeType::Pointer
MakeVolume()
{
  auto                   image = VolumeType::New();
  VolumeType::RegionType region;
  region.SetSize({ { 12, 10, 7 } });
  image->SetRegions(region);
  const double spacing[3] = { 0.8, 0.9, 1.5 };
  image->SetSpacing(spacing);
  const double origin[3] = { -10.0, 20.5, 31.25 };
  image->SetOrigin(origin);
  VolumeType::DirectionType direction;
  const double              a = 30.0 * itk::Math::pi / 180.0;
  direction.Fill(0.0);
  direction(0, 0) = std::cos(a);
  direction(1, 0) = std::sin(a);
  direction(0, 1) = -std::sin(a);
  direction(1, 1) = std::cos(a);
  direction(2, 2) = 1.0;
  image->SetDirection(direction);
  image->Allocate();
  float * p = image->GetBufferPointer();
  for (size_t k = 0; k < region.GetNumberOfPixels(); ++k)
  {
    p[k] = static_cast<float>(static_cast<int>((k * 37) % 3000) - 1000);
  }
  return image;
}

/** Writes `volume` as one DICOM file per slice with a rescale intercept of
 * -1024 as CT scanners do (GDCMImageIO applies it on writing: the file
 * stores HU + 1024). `positionShift` moves the
 * position of slice k by k times it (a gantry tilt). */
void
WriteDICOMSeries(const VolumeType *  volume,
                 const std::string & folder,
                 const std::string & seriesUID,
                 double              positionShift = 0.0,
                 const std::string & prefix = "slice")
{
  using SliceType = itk::Image<short, 3>;
  const auto size = volume->GetLargestPossibleRegion().GetSize();
  for (unsigned k = 0; k < size[2]; ++k)
  {
    auto                  slice = SliceType::New();
    SliceType::RegionType region;
    region.SetSize({ { size[0], size[1], 1 } });
    slice->SetRegions(region);
    slice->SetSpacing(volume->GetSpacing());
    slice->SetDirection(volume->GetDirection());
    VolumeType::PointType origin;
    volume->TransformIndexToPhysicalPoint({ { 0, 0, static_cast<itk::IndexValueType>(k) } }, origin);
    origin[0] += positionShift * k;
    slice->SetOrigin(origin);
    slice->Allocate();
    const size_t perSlice = size[0] * size[1];
    for (size_t i = 0; i < perSlice; ++i)
    {
      slice->GetBufferPointer()[i] = static_cast<short>(volume->GetBufferPointer()[k * perSlice + i]);
    }
    auto                      io = itk::GDCMImageIO::New();
    itk::MetaDataDictionary & dict = slice->GetMetaDataDictionary();
    itk::EncapsulateMetaData<std::string>(dict, "0008|0060", "CT");
    itk::EncapsulateMetaData<std::string>(dict, "0028|0004", "MONOCHROME2");
    itk::EncapsulateMetaData<std::string>(dict, "0020|000d", "1.2.826.0.1.3680043.2.1125.1");
    itk::EncapsulateMetaData<std::string>(dict, "0020|000e", seriesUID);
    itk::EncapsulateMetaData<std::string>(dict, "0008|103e", "test series");
    itk::EncapsulateMetaData<std::string>(dict, "0020|0013", std::to_string(k + 1));
    itk::EncapsulateMetaData<std::string>(dict, "0028|1052", "-1024");
    itk::EncapsulateMetaData<std::string>(dict, "0028|1053", "1");
    io->SetMetaDataDictionary(dict);
    io->KeepOriginalUIDOn();
    auto writer = itk::ImageFileWriter<SliceType>::New();
    writer->SetInput(slice);
    writer->SetImageIO(io);
    writer->SetFileName(folder + "/" + prefix + std::to_string(100 + k) + ".dcm");
    writer->Update();
  }
}

std::string
ReadError(const std::string & fileName)
{
  try
  {
    itk::spinereg::ReadImage<VolumeType>(fileName, "CT");
  }
  catch (const itk::ExceptionObject & e)
  {
    return itk::spinereg::OneLineMessage(e.GetDescription());
  }
  return "";
}

void
Truncate(const std::string & fileName, double fraction)
{
  const auto size = fs::file_size(fileName);
  fs::resize_file(fileName, static_cast<std::uintmax_t>(size * fraction));
}
} // namespace

TEST(SpineRegIO, DICOMSeriesKeepsHUAndGeometry)
{
  TempFolder folder("dicom");
  auto       volume = MakeVolume();
  WriteDICOMSeries(volume, folder.Path(), "1.2.826.0.1.3680043.2.1125.7");
  // The files carry the rescale, so reading them right means applying it.
  auto probe = itk::GDCMImageIO::New();
  probe->SetFileName(folder / "slice100.dcm");
  probe->ReadImageInformation();
  EXPECT_DOUBLE_EQ(probe->GetRescaleIntercept(), -1024.0);

  itk::spinereg::DICOMSeriesInfo info;
  auto                           read = itk::spinereg::ReadImage<VolumeType>(folder.Path(), "CT", "", &info);
  EXPECT_EQ(info.NumberOfSeries, 1u);
  EXPECT_EQ(info.NumberOfSlices, 7u);
  EXPECT_NEAR(info.SliceSpacing, 1.5, 1e-4);
  EXPECT_EQ(info.Description, "test series");
  ASSERT_EQ(read->GetLargestPossibleRegion().GetSize(), volume->GetLargestPossibleRegion().GetSize());
  for (unsigned d = 0; d < 3; ++d)
  {
    EXPECT_NEAR(read->GetSpacing()[d], volume->GetSpacing()[d], 1e-4);
    EXPECT_NEAR(read->GetOrigin()[d], volume->GetOrigin()[d], 1e-3);
    for (unsigned e = 0; e < 3; ++e)
    {
      EXPECT_NEAR(read->GetDirection()(d, e), volume->GetDirection()(d, e), 1e-5);
    }
  }
  // The rescale intercept applied: the values are HU again, voxel by voxel.
  const size_t n = volume->GetLargestPossibleRegion().GetNumberOfPixels();
  size_t       wrong = 0;
  for (size_t k = 0; k < n; ++k)
  {
    if (read->GetBufferPointer()[k] != volume->GetBufferPointer()[k] && wrong++ < 3)
    {
      ADD_FAILURE() << "voxel " << k << ": " << read->GetBufferPointer()[k] << " instead of "
                    << volume->GetBufferPointer()[k];
    }
  }
  EXPECT_EQ(wrong, 0u);
}

TEST(SpineRegIO, DICOMFolderWithTwoSeriesTakesTheLargestOrTheNamedOne)
{
  TempFolder folder("two_series");
  auto       volume = MakeVolume();
  WriteDICOMSeries(volume, folder.Path(), "1.2.826.0.1.3680043.2.1125.21");
  // A second, shorter series (a scout-like stack of 3 slices) in the same folder.
  auto                   small = VolumeType::New();
  VolumeType::RegionType region;
  region.SetSize({ { 12, 10, 3 } });
  small->SetRegions(region);
  small->SetSpacing(volume->GetSpacing());
  small->Allocate();
  small->FillBuffer(40.0f);
  WriteDICOMSeries(small, folder.Path(), "1.2.826.0.1.3680043.2.1125.99", 0.0, "other");

  itk::spinereg::DICOMSeriesInfo info;
  auto                           largest = itk::spinereg::ReadImage<VolumeType>(folder.Path(), "CT", "", &info);
  EXPECT_EQ(info.NumberOfSeries, 2u);
  EXPECT_EQ(largest->GetLargestPossibleRegion().GetSize()[2], 7u);
  EXPECT_EQ(info.SeriesIdentifier.rfind("1.2.826.0.1.3680043.2.1125.21", 0), 0u) << info.SeriesIdentifier;

  auto named = itk::spinereg::ReadImage<VolumeType>(folder.Path(), "CT", "1.2.826.0.1.3680043.2.1125.99", &info);
  EXPECT_EQ(named->GetLargestPossibleRegion().GetSize()[2], 3u);
  EXPECT_FLOAT_EQ(named->GetBufferPointer()[0], 40.0f);

  // A prefix of both identifiers is ambiguous; an unknown one names what is there.
  EXPECT_THROW(itk::spinereg::ReadImage<VolumeType>(folder.Path(), "CT", "1.2.826.0.1.3680043.2.1125."),
               itk::ExceptionObject);
  try
  {
    itk::spinereg::ReadImage<VolumeType>(folder.Path(), "CT", "9.9.9");
    FAIL() << "an unknown series was accepted";
  }
  catch (const itk::ExceptionObject & e)
  {
    EXPECT_NE(std::string(e.GetDescription()).find("1.2.826.0.1.3680043.2.1125.99"), std::string::npos);
  }
}

TEST(SpineRegIO, DICOMSeriesWithAMissingSliceOrAGantryTiltIsRefused)
{
  {
    TempFolder folder("missing");
    WriteDICOMSeries(MakeVolume(), folder.Path(), "1.2.826.0.1.3680043.2.1125.31");
    fs::remove(folder / "slice103.dcm");
    const std::string m = ReadError(folder.Path());
    EXPECT_NE(m.find("spacing varies"), std::string::npos) << m;
  }
  {
    TempFolder folder("tilt");
    WriteDICOMSeries(MakeVolume(), folder.Path(), "1.2.826.0.1.3680043.2.1125.32", 0.3);
    const std::string m = ReadError(folder.Path());
    EXPECT_NE(m.find("gantry tilt"), std::string::npos) << m;
  }
  {
    TempFolder folder("empty");
    std::ofstream(folder / "notes.txt") << "not DICOM\n";
    const std::string m = ReadError(folder.Path());
    EXPECT_NE(m.find("no DICOM series"), std::string::npos) << m;
  }
  // A DICOM folder is a 3D image: a 2D reader refuses it.
  TempFolder folder("as2d");
  WriteDICOMSeries(MakeVolume(), folder.Path(), "1.2.826.0.1.3680043.2.1125.33");
  using SliceImageType = itk::Image<float, 2>;
  EXPECT_THROW(itk::spinereg::ReadImage<SliceImageType>(folder.Path(), "X-ray"), itk::ExceptionObject);
}

TEST(SpineRegIO, TruncatedFilesAreRefusedAndWholeOnesRead)
{
  TempFolder folder("truncated");
  auto       volume = MakeVolume();
  for (const std::string name : { "ct.nii.gz", "ct.nii", "ct.mha", "ct.mhd" })
  {
    for (bool compress : { false, true })
    {
      const std::string file = folder / (std::string(compress ? "c_" : "u_") + name);
      auto              writer = itk::ImageFileWriter<VolumeType>::New();
      writer->SetInput(volume);
      writer->SetFileName(file);
      writer->SetUseCompression(compress);
      writer->Update();
      EXPECT_EQ(ReadError(file), "") << file;
      // Cut the file holding the pixels (the .raw or .zraw beside an .mhd).
      std::string data = file;
      if (name == "ct.mhd")
      {
        data = file.substr(0, file.size() - 4) + (compress ? ".zraw" : ".raw");
      }
      Truncate(data, 0.6);
      const std::string m = ReadError(file);
      EXPECT_NE(m.find("truncated or corrupt"), std::string::npos) << file << ": " << m;
      EXPECT_NE(m.find(file), std::string::npos) << m;
    }
  }
  // A damaged byte inside a gzip stream fails its checksum.
  const std::string file = folder / "damaged.nii.gz";
  itk::spinereg::WriteImageAtomic(volume.GetPointer(), file);
  {
    std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(fs::file_size(file) / 2));
    f.put('\x5a');
  }
  EXPECT_NE(ReadError(file), "");
  // Empty and missing files say so.
  std::ofstream(folder / "empty.nii.gz").close();
  EXPECT_NE(ReadError(folder / "empty.nii.gz").find("empty (0 bytes)"), std::string::npos);
  EXPECT_NE(ReadError(folder / "none.nii.gz").find("no such readable file"), std::string::npos);
}

TEST(SpineRegIO, LabelMapsStoredAsFloatsMustHoldIntegers)
{
  TempFolder folder("labels");
  auto       volume = MakeVolume();
  volume->FillBuffer(22.0f);
  const std::string file = folder / "labels.nii.gz";
  itk::spinereg::WriteImageAtomic(volume.GetPointer(), file);
  using LabelType = itk::Image<unsigned short, 3>;
  auto labels = itk::spinereg::ReadImage<LabelType>(file, "label map");
  EXPECT_EQ(labels->GetBufferPointer()[5], 22);
  volume->GetBufferPointer()[5] = 22.5f;
  itk::spinereg::WriteImageAtomic(volume.GetPointer(), file);
  EXPECT_THROW(itk::spinereg::ReadImage<LabelType>(file, "label map"), itk::ExceptionObject);
  volume->GetBufferPointer()[5] = -3.0f;
  itk::spinereg::WriteImageAtomic(volume.GetPointer(), file);
  EXPECT_THROW(itk::spinereg::ReadImage<LabelType>(file, "label map"), itk::ExceptionObject);
}

TEST(SpineRegIO, OneLineMessageDropsITKPrefixesAndLineBreaks)
{
  EXPECT_EQ(itk::spinereg::OneLineMessage("ITK ERROR: NrrdImageIO(0x55e1a2b3c4d0): Read: bad\n  file\n"),
            "Read: bad file");
  EXPECT_EQ(itk::spinereg::OneLineMessage("ITK ERROR: cannot read CT \"a.nii\": ITK ERROR: empty"),
            "cannot read CT \"a.nii\": empty");
}
