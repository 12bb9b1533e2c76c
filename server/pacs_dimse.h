// DIMSE query/retrieve for a PACS without DICOMweb (--pacs-dimse AE@host:port), on DCMTK's DcmSCU:
// C-FIND (Study Root) at study and series level, and C-MOVE of a series to SurLens's own storage
// node (--dicom-port, server/dicom_scp.h), which stores the images into the archive. The PACS must
// know SurLens's AE title, host and port, and SurLens must list the PACS in --dicom-peers. One
// association per call; Nagle's algorithm is off (TCP_NODELAY, see docs/PACS.md).
#pragma once

#include <memory>

#include "server/pacs_client.h"

namespace surlens::server {

// `calling_ae`: SurLens's AE title (also the C-MOVE destination).
std::unique_ptr<PacsClient> MakeDimseClient(const std::string& calling_ae,
                                            const std::string& called_ae, const std::string& host,
                                            int port);

}  // namespace surlens::server
